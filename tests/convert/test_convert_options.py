"""ConvertOptions: errors name the field (the CLI names the flag); an episode's identity depends on what it should."""

from __future__ import annotations

import pytest

from cli.cmd_convert import OPTION_FLAGS
from cli.cmd_convert import command as convert_command
from cli.common import with_flags
from huron_data.convert import ConvertOptions, EpisodeTask, convert
from huron_data.stage import OptionError
from tests.bagfactory import BagSpec, write_ros1_bag
from tests.convert.test_convert_robust import assert_one_line_error, run_cli


@pytest.mark.parametrize(
    ("fields", "match"),
    [
        ({"inputs": ()}, r"ConvertOptions\.inputs: give at least one recording"),
        ({"image_sizes": {"panorama": (32, 16)}}, r"image_sizes: unknown camera 'panorama'; .*spherical, fisheye"),
        ({"image_sizes": {"spherical": (32, 0)}}, r"image_sizes: the size of 'spherical' must be \(width, height\)"),
        ({"topics": {"laser": "/scan"}}, r"topics: unknown role 'laser'; roles of profile 'huron': .*scan"),
        ({"profile": "no_such_profile"}, r"profile: unknown profile 'no_such_profile'"),
        ({"jpeg_quality": 0}, r"jpeg_quality: must be a whole number from 1 to 100"),
        ({"pose_tolerance_ns": -1}, r"pose_tolerance_ns: must be a whole number of nanoseconds"),
        ({"workers": 0}, r"workers: must be a whole number of at least 1"),
    ],
)
def test_option_errors_name_the_field(fields, match):
    with pytest.raises(OptionError, match=match) as err:
        ConvertOptions(**{"inputs": ("run.bag",), **fields})
    assert err.value.option == next(iter(fields))
    assert "--" not in str(err.value)


def test_inputs_are_kept_as_a_tuple_of_str(tmp_path):
    assert ConvertOptions(inputs=tmp_path / "a.bag").inputs == (str(tmp_path / "a.bag"),)
    assert ConvertOptions(inputs=[tmp_path / "a.bag", "b.bag"]).inputs == (str(tmp_path / "a.bag"), "b.bag")
    opts = ConvertOptions(inputs=("a.bag",), image_sizes={"spherical": [64, 32]}, workers=3)
    assert opts.image_sizes == {"spherical": (64, 32)}
    assert "workers" not in opts.to_json() and "fsync" not in opts.to_json()


def test_the_episode_key_depends_on_the_episode_not_on_the_run():
    base = ConvertOptions(inputs=("a.bag",))

    def key(**fields):
        task = EpisodeTask("a", ["a.bag"], "/out", ConvertOptions(**{"inputs": ("a.bag",), **fields}))
        return task.key()

    same = key()
    assert key(inputs=("a.bag", "b.bag", "c.bag")) == same
    assert key(workers=4, keep_going=True, fsync=False, source_sha256=False, group_splits=False) == same
    for changed in (
        {"image_sizes": {"spherical": (64, 32)}},
        {"jpeg_quality": 80},
        {"recover": True},
        {"pose_tolerance_ns": 1},
        {"scan_tolerance_ns": 1},
        {"topics": {"scan": "/base_scan"}},
    ):
        assert key(**changed) != same, changed
    # the run's labels reach an episode with its sidecar's (EpisodeTask.labels)
    assert EpisodeTask("a", ["a.bag"], "/out", base, labels={"subset": "naive"}).key() != same


def test_a_rerun_with_more_inputs_skips_what_is_converted(tmp_path):
    a = write_ros1_bag(tmp_path / "a.bag", BagSpec(duration_s=1))
    b = write_ros1_bag(tmp_path / "b.bag", BagSpec(duration_s=1, start_ns=1_800_000_000_000_000_000))
    first = convert([a], tmp_path / "ds", progress=False)
    assert [r.status for r in first.results] == ["done"]
    second = convert([a, b], tmp_path / "ds", workers=2, progress=False)
    assert {r.episode_id: r.status for r in second.results} == {"a": "skipped", "b": "done"}
    assert second.summary["episodes"] == 2


def test_library_failures_name_option_fields_and_the_cli_names_flags(tmp_path, realbags):
    report = convert([realbags / "broken_index_demo.bag"], tmp_path / "ds", topics={"scan": "/scan"}, progress=False)
    (failed,) = report.failed
    assert "pass recover=True" in failed.reason and "--recover" not in failed.reason
    assert "pass --recover" in with_flags(failed.reason, convert_command, OPTION_FLAGS)
    hint = "choose with topics={'spherical': '/cam'} or topics={'fisheye': '/cam'}; or pass profile=FILE"
    assert with_flags(hint, convert_command, OPTION_FLAGS) == (
        "choose with --topic spherical=/cam or --topic fisheye=/cam; or pass --profile FILE"
    )
    assert with_flags("image_sizes={'fisheye': (W, H)}", convert_command, OPTION_FLAGS) == "--image-size fisheye=WxH"
    assert with_flags("by_type=True and msg_paths=[DIR]", convert_command, OPTION_FLAGS) == (
        "by_type=True and msg_paths=[DIR]"  # not options of convert: left as they are
    )


def test_a_bad_option_is_one_line_naming_the_flag(tmp_path, capsys):
    bag = write_ros1_bag(tmp_path / "t.bag", BagSpec(duration_s=1))
    code, _, err = run_cli(["convert", bag, "-o", tmp_path / "ds", "--image-size", "panorama=32x16"], capsys)
    assert code == 2
    assert_one_line_error(err, "--image-size: unknown camera 'panorama'")
    assert len([ln for ln in err.splitlines() if ln.strip()]) == 1 and "image_sizes" not in err
    code, _, err = run_cli(["convert", bag, "-o", tmp_path / "ds", "--profile", "nope"], capsys)
    assert code == 2 and err.startswith("huron-data: error: --profile: unknown profile 'nope'")
    assert not (tmp_path / "ds").exists()  # options are checked before anything is written
