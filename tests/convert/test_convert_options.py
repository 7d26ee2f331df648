"""ConvertOptions: errors name the field (the CLI names the flag); an episode's identity depends on what it should;
what the options mean for the profile is checked by run_convert's plan, not by constructing them; library
messages carry structured option hints that the CLI writes with its flags."""

from __future__ import annotations

import builtins
import os
import pickle
from pathlib import Path

import pytest

from cli.cmd_convert import command as convert_command
from cli.options import say
from huron_data.convert import ConvertOptions, EpisodeTask, convert, run_convert
from huron_data.convert.inputs import RecordingRef, SourceFile
from huron_data.errors import Hint, Message, Placeholder, ReaderError, message_of
from huron_data.readers.profile import load_profile
from huron_data.stage import OptionError
from tests.bagfactory import BagSpec, write_ros1_bag
from tests.convert.test_convert_robust import assert_one_line_error, run_cli


@pytest.mark.parametrize(
    ("fields", "match"),
    [
        ({"inputs": ()}, r"ConvertOptions\.inputs: give at least one recording"),
        ({"image_sizes": {"spherical": (32, 0)}}, r"image_sizes: the size of 'spherical' must be \(width, height\)"),
        ({"camera_models": {"spherical": "fisheye"}}, r"camera_models: the model of 'spherical' must be one of"),
        ({"profile": ""}, r"profile: must be a built-in profile's name or a YAML file's path"),
        ({"jpeg_quality": 0}, r"jpeg_quality: must be a whole number from 1 to 100"),
        ({"pose_tolerance_ns": -1}, r"pose_tolerance_ns: must be a whole number of nanoseconds"),
        ({"workers": 0}, r"workers: must be a whole number of at least 1"),
    ],
)
def test_value_errors_name_the_field(fields, match):
    with pytest.raises(OptionError, match=match) as err:
        ConvertOptions(**{"inputs": ("run.bag",), **fields})
    assert err.value.option == next(iter(fields))
    assert "--" not in str(err.value)


@pytest.mark.parametrize(
    ("fields", "match"),
    [
        ({"image_sizes": {"panorama": (32, 16)}}, r"image_sizes: unknown camera 'panorama'; .*spherical, fisheye"),
        ({"camera_models": {"thermal": "pinhole"}}, r"camera_models: unknown camera 'thermal'; .*spherical, fisheye"),
        ({"topics": {"laser": "/scan"}}, r"topics: unknown role 'laser'; roles of profile 'huron': .*scan"),
        ({"profile": "no_such_profile"}, r"profile: unknown profile 'no_such_profile'; built-in profiles: huron"),
        (
            {"camera_models": {"spherical": "pinhole"}},
            r"camera_models: 'spherical' as 'pinhole' needs intrinsics in pixels .*\(profile=FILE, docs/CAMERAS.md\)",
        ),
    ],
)
def test_profile_errors_come_from_the_plan_naming_the_field(tmp_path, fields, match):
    bag = write_ros1_bag(tmp_path / "t.bag", BagSpec(duration_s=1, roles=("odometry",)))
    options = ConvertOptions(**{"inputs": (str(bag),), **fields})  # the values themselves are fine
    with pytest.raises(OptionError, match=r"ConvertOptions\." + match) as err:
        run_convert(tmp_path / "ds", options, progress=False)
    assert err.value.option == next(iter(fields))
    assert "--" not in str(err.value)
    assert not (tmp_path / "ds").exists()  # planned before anything is written


def test_validate_does_no_io(tmp_path, monkeypatch):
    """Constructing options touches no file: a profile that does not exist and inputs that do not exist make
    valid options; run_convert then fails naming the option, as constructing them did before."""

    def no_io(*args, **kwargs):
        raise AssertionError(f"ConvertOptions touched the file system: {args}")

    import huron_data.cameras.models  # noqa: F401  (imported before the file system is closed)

    with monkeypatch.context() as m:
        for module, name in ((builtins, "open"), (os, "stat"), (os, "open"), (os, "scandir"), (os, "listdir")):
            m.setattr(module, name, no_io)
        options = ConvertOptions(
            inputs=(str(tmp_path / "nowhere.bag"),),
            profile="no_such_profile",
            topics={"laser": "/scan"},
            image_sizes={"panorama": (32, 16)},
            camera_models={"thermal": "equirectangular"},
        )
    assert options.profile == "no_such_profile"
    with pytest.raises(OptionError, match=r"^ConvertOptions\.profile: unknown profile 'no_such_profile'") as err:
        run_convert(tmp_path / "ds", options, progress=False)
    assert err.value.option == "profile"
    fine_profile = ConvertOptions(inputs=(str(tmp_path / "nowhere.bag"),))
    with pytest.raises(Exception, match=r"nowhere\.bag does not exist"):
        run_convert(tmp_path / "ds", fine_profile, progress=False)
    assert not (tmp_path / "ds").exists()


def test_inputs_are_kept_as_a_tuple_of_str(tmp_path):
    assert ConvertOptions(inputs=tmp_path / "a.bag").inputs == (str(tmp_path / "a.bag"),)
    assert ConvertOptions(inputs=[tmp_path / "a.bag", "b.bag"]).inputs == (str(tmp_path / "a.bag"), "b.bag")
    opts = ConvertOptions(inputs=("a.bag",), image_sizes={"spherical": [64, 32]}, workers=3)
    assert opts.image_sizes == {"spherical": (64, 32)}
    assert "workers" not in opts.to_json() and "fsync" not in opts.to_json()


def test_the_episode_key_depends_on_the_episode_not_on_the_run():
    recording = RecordingRef("ros1", (SourceFile(Path("a.bag"), 10, 1),), "a")
    huron = load_profile("huron")
    base = ConvertOptions(inputs=("a.bag",))

    def key(profile=huron, **fields):
        task = EpisodeTask("a", recording, "/out", ConvertOptions(**{"inputs": ("a.bag",), **fields}), profile)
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
    assert key(profile=load_profile("oxe_sac_son")) != same  # the profile's bytes (Profile.sha256)
    assert huron.sha256 == __import__("hashlib").sha256(Path(huron.path).read_bytes()).hexdigest()
    # the run's labels reach an episode with its sidecar's (EpisodeTask.labels)
    assert EpisodeTask("a", recording, "/out", base, huron, labels={"subset": "naive"}).key() != same


def test_a_rerun_with_more_inputs_skips_what_is_converted(tmp_path):
    a = write_ros1_bag(tmp_path / "a.bag", BagSpec(duration_s=1))
    b = write_ros1_bag(tmp_path / "b.bag", BagSpec(duration_s=1, start_ns=1_800_000_000_000_000_000))
    first = convert([a], tmp_path / "ds", progress=False)
    assert [r.status for r in first.results] == ["done"]
    second = convert([a, b], tmp_path / "ds", workers=2, progress=False)
    assert {r.episode_id: r.status for r in second.results} == {"a": "skipped", "b": "done"}
    assert second.summary["episodes"] == 2


# ----------------------------------------------------------------- structured hints


FLAGS = {"recover": "--recover", "topics": "--topic", "profile": "--profile", "image_sizes": "--image-size"}


@pytest.mark.parametrize(
    ("hint", "python", "cli"),
    [
        (Hint("recover", True), "recover=True", "--recover"),
        (Hint("topics", {"scan": "/b"}), "topics={'scan': '/b'}", "--topic scan=/b"),
        (Hint("profile", Placeholder("FILE")), "profile=FILE", "--profile FILE"),
        (
            Hint("image_sizes", {"fisheye": (Placeholder("W"), Placeholder("H"))}, cli="fisheye=WxH"),
            "image_sizes={'fisheye': (W, H)}",
            "--image-size fisheye=WxH",
        ),
        (
            Hint("image_sizes", {"fisheye": (160, 120)}),
            "image_sizes={'fisheye': (160, 120)}",
            "--image-size fisheye=160x120",
        ),
        (Hint("profile", Placeholder("NAME"), cli=""), "profile=NAME", "--profile"),
        (Hint("msg_paths", [Placeholder("DIR")]), "msg_paths=[DIR]", "msg_paths=[DIR]"),  # no flag: the Python form
    ],
)
def test_a_hint_has_a_python_and_a_command_line_form(hint, python, cli):
    assert str(hint) == python
    assert Message("pass ", hint).render(FLAGS.get) == f"pass {cli}"
    assert say(Message("pass ", hint), convert_command) == f"pass {cli}"  # convert's own flags


def test_a_message_is_its_python_form_and_keeps_its_hints_when_wrapped_and_pickled():
    inner = Message("choose with ", Hint("topics", {"spherical": "/cam"}), " or ", Hint("topics", {"fisheye": "/cam"}))
    outer = Message("x.bag: ", inner, "; or pass ", Hint("profile", Placeholder("FILE")))
    assert isinstance(outer, str)
    assert (
        outer == "x.bag: choose with topics={'spherical': '/cam'} or topics={'fisheye': '/cam'}; or pass profile=FILE"
    )
    assert (
        outer.render(FLAGS.get)
        == "x.bag: choose with --topic spherical=/cam or --topic fisheye=/cam; or pass --profile FILE"
    )
    assert [h.field for h in outer.hints] == ["topics", "topics", "profile"]
    err = pickle.loads(pickle.dumps(ReaderError(outer)))  # errors cross process boundaries (the pool, Ray)
    assert isinstance(message_of(err), Message) and message_of(err).render(FLAGS.get) == outer.render(FLAGS.get)
    assert message_of(ReaderError("plain")) == "plain" and say("by_type=True and msg_paths=[DIR]", convert_command) == (
        "by_type=True and msg_paths=[DIR]"  # plain text is never rewritten
    )
    with pytest.raises(TypeError, match="text and hints"):
        Message("a", 3)  # type: ignore[arg-type]


def test_library_failures_name_option_fields_and_the_cli_names_flags(tmp_path, realbags):
    # on the pool: the failure's message and its hints come back from a worker process
    report = convert(
        [realbags / "broken_index_demo.bag", realbags / "tilt_laser.bag"],
        tmp_path / "ds",
        topics={"scan": "/scan"},
        keep_going=True,
        workers=2,
        progress=False,
    )
    (failed,) = report.failed
    assert isinstance(failed.reason, Message) and [h.field for h in failed.reason.hints] == ["recover"]
    assert "pass recover=True" in failed.reason and "--recover" not in failed.reason
    assert "pass --recover to read it by scanning the chunks" in say(failed.reason, convert_command)
    # the manifest keeps the Python form
    from huron_data.format.reader import Dataset

    assert "pass recover=True" in Dataset(tmp_path / "ds").manifest.episodes["broken_index_demo"].reason


def test_the_cli_writes_the_hints_with_its_flags(tmp_path, realbags, capsys):
    code, _, err = run_cli(["convert", realbags / "broken_index_demo.bag", "-o", tmp_path / "a", "-q"], capsys)
    assert code == 1 and "pass --recover to read it by scanning the chunks instead" in err
    code, _, err = run_cli(["convert", realbags / "aruco_images.bag", "-o", tmp_path / "b", "-q"], capsys)
    cam = "/raspicam_node/image/compressed"
    assert code == 1 and f"choose with --topic spherical={cam} or --topic fisheye={cam}" in err
    code, _, err = run_cli(["convert", realbags / "aruco_transforms.bag", "-o", tmp_path / "c", "-q"], capsys)
    assert code == 1 and "pass --topic ROLE=/name or --profile FILE" in err


def test_a_bad_option_is_one_line_naming_the_flag(tmp_path, capsys):
    bag = write_ros1_bag(tmp_path / "t.bag", BagSpec(duration_s=1))
    code, _, err = run_cli(["convert", bag, "-o", tmp_path / "ds", "--image-size", "panorama=32x16"], capsys)
    assert code == 2
    assert_one_line_error(err, "--image-size: unknown camera 'panorama'")
    assert len([ln for ln in err.splitlines() if ln.strip()]) == 1 and "image_sizes" not in err
    code, _, err = run_cli(["convert", bag, "-o", tmp_path / "ds", "--profile", "nope"], capsys)
    assert code == 2 and err.startswith("huron-data: error: --profile: unknown profile 'nope'")
    code, _, err = run_cli(["convert", bag, "-o", tmp_path / "ds", "--camera-model", "fisheye=pinhole"], capsys)
    assert code == 2 and err.strip() == (
        "huron-data: error: --camera-model: 'fisheye' as 'pinhole' needs intrinsics in pixels (fx, cx, cy): "
        "declare them in a profile (--profile FILE, docs/CAMERAS.md) instead"
    )
    assert not (tmp_path / "ds").exists()  # options are checked before anything is written
