"""The commands of simulate, synth, view and calibrate are built from the declarations of their options classes:
every click default is the class's, every flag the declared one, the scene window is declared once, and a value the
library refuses is reported under the flag the user typed."""

from __future__ import annotations

from dataclasses import fields

import click
import pytest

from cli.cmd_calibrate import command as calibrate
from cli.cmd_simulate import command as simulate
from cli.cmd_synth import command as synth
from cli.cmd_view import command as view
from cli.options import defaults_of, flag_for
from huron_data.cameras.models import PROJECTIONS, Lens
from huron_data.options import declared_defaults, declared_options
from huron_data.sim.options import BagFormat, SimulateOptions, SphericalModel, SynthOptions
from huron_data.sim.social_force import SocialForceParams
from huron_data.stage import OptionError
from huron_data.viewers.options import ViewOptions
from huron_data.viewers.window import ImageSize, SceneWindow


def _flags(command: click.Command) -> dict[str, list[str]]:
    return {str(p.name): sorted(p.opts) for p in command.params if isinstance(p, click.Option)}


@pytest.mark.parametrize(
    "command, classes",
    [
        (simulate, (SimulateOptions, SocialForceParams)),
        (synth, (SynthOptions,)),
        (view, (ViewOptions,)),
    ],
    ids=["simulate", "synth", "view"],
)
def test_every_click_default_is_the_declared_one(command, classes):
    got = defaults_of(command)
    for cls in classes:
        for name, default in declared_defaults(cls).items():
            assert got[name] == default, (cls.__name__, name)
            assert flag_for(command, name).split("/")[-1] == next(
                d.flag for d in declared_options(cls) if d.name == name
            )


def test_the_commands_keep_their_flags_and_defaults():
    """The command-line surface as it was before the options were declared (plus simulate's executor flags)."""
    sim = defaults_of(simulate)
    assert {k: sim[k] for k in ("n_scenarios", "steps", "seed", "batch_size", "workers", "tau", "v0", "sigma")} == {
        "n_scenarios": 10000,
        "steps": 80,
        "seed": 0,
        "batch_size": 2000,
        "workers": 1,
        "tau": 0.5,
        "v0": 2.1,
        "sigma": 0.3,
    }
    assert sim["shorten_range"] == (0.3, 1.0) and sim["dt"] == pytest.approx(1 / 3)
    flags = _flags(simulate)
    assert flags["n_scenarios"] == ["--scenarios"] and flags["robot_radius_circle"] == ["--robot-radius"]
    assert flags["ped_radius_circle"] == ["--ped-radius"] and flags["workers"] == ["--workers", "-j"]
    assert {"executor", "ray_address", "task_cpus", "task_gpus", "max_retries"} <= set(sim)
    params = {p.name: p for p in simulate.params}
    assert params["shorten_range"].nargs == 2
    assert (params["n_scenarios"].type.min, params["n_scenarios"].type.max) == (1, 2**31 - 1)
    assert (params["steps"].type.min, params["steps"].type.max) == (1, 32767)

    syn = {p.name: p for p in synth.params}
    assert _flags(synth)["fmt"] == ["--format"]
    assert list(syn["fmt"].type.choices) == ["ros1", "ros2-mcap"] == list(BagFormat.values())
    assert list(syn["spherical_model"].type.choices) == list(SphericalModel.values())
    assert defaults_of(synth)["tag_family"] == "apriltag_36h11" and syn["tag_family"].metavar == "NAME"

    got = _flags(view)
    assert got["episodes"] == ["--episode"] and got["out"] == ["--output", "-o"]
    assert got["start_s"] == ["--start"] and got["end_s"] == ["--end"] and got["trail_s"] == ["--trail"]
    assert got["images"] == ["--small-images"] and got["workers"] == ["--workers", "-j"]
    assert {k: defaults_of(view)[k] for k in ("port", "web_port", "trail_s", "images", "panorama")} == {
        "port": 9876,
        "web_port": 9090,
        "trail_s": 2.0,
        "images": "full",
        "panorama": False,
    }


def test_the_scene_window_is_declared_once_for_every_viewer():
    window = [f.name for f in fields(SceneWindow)]
    assert window == ["chain", "start_s", "end_s", "images", "trail_s", "panorama"]
    assert [d.flag for d in declared_options(SceneWindow)] == [
        "--chain",
        "--start",
        "--end",
        "--small-images",
        "--trail",
        "--panorama",
    ]
    assert issubclass(ViewOptions, SceneWindow)
    got = ViewOptions(episodes=("e",), out="x.rrd", images="small")
    assert got.images is ImageSize.SMALL and got.to_json()["images"] == "small"
    # the window's checks are the base's: a view fails on them as any viewer's options do
    with pytest.raises(OptionError, match=r"ViewOptions\.end_s: must be after the start \(5 s\), not 2"):
        ViewOptions(episodes=("e",), out="x.rrd", start_s=5.0, end_s=2.0)
    with pytest.raises(OptionError, match=r"ViewOptions\.images: must be one of full, small, got 'tiny'"):
        ViewOptions(episodes=("e",), out="x.rrd", images="tiny")


def test_calibrate_takes_what_it_does_not_measure_from_the_lens_model():
    lens = {f.name: f.default for f in fields(Lens)}
    params = {p.name: p for p in calibrate.params}
    assert params["fov_deg"].default == lens["fov_deg"] == 190.0
    assert params["projection"].default == lens["projection"]
    assert tuple(params["projection"].type.choices) == PROJECTIONS


def _error_line(capsys, args: list[str]) -> tuple[int, str]:
    from cli.main import main

    capsys.readouterr()
    with pytest.raises(SystemExit) as info:
        main(args)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return int(info.value.code or 0), lines[0]


@pytest.mark.parametrize(
    "args, line",
    [
        (
            ["--scenarios", "3", "--dt", "0.5", "--tau", "0.2"],
            "--dt: must be below 2 * tau = 0.4 s, or the relaxation term diverges; got 0.5",
        ),
        (["--scenarios", "3", "--shorten-range", "0.8", "0.2"], "--shorten-range: must satisfy 0 <= low <= high <= 1"),
    ],
)
def test_simulate_names_the_declared_flag(tmp_path, capsys, args, line):
    code, got = _error_line(capsys, ["simulate", "-o", str(tmp_path / "sim"), "--no-progress", *args])
    assert code == 2 and got.startswith(f"huron-data: error: {line}"), got
    assert not (tmp_path / "sim").exists()


def test_synth_names_the_declared_flag(tmp_path, capsys):
    code, got = _error_line(capsys, ["synth", "-o", str(tmp_path / "s"), "--tag-family", "nope", "--no-progress"])
    assert code == 2 and got.startswith("huron-data: error: --tag-family: "), got
    assert "nope" in got and not (tmp_path / "s").exists()
    # a value outside the declared choices is refused by click itself, under the declared flag
    from cli.main import main

    with pytest.raises(SystemExit) as info:
        main(["synth", "-o", str(tmp_path / "s"), "--format", "ros3"])
    err = capsys.readouterr().err
    assert info.value.code == 2 and "Invalid value for '--format': 'ros3' is not one of 'ros1', 'ros2-mcap'." in err


@pytest.mark.parametrize(
    "args, line",
    [
        (["--start", "5", "--end", "2", "-o", "x.rrd"], "--end: must be after the start (5 s), not 2.0"),
        (
            ["--web", "--port", "9000", "--web-port", "9000"],
            "--web-port: must differ from port (9000): one serves the page, the other the data",
        ),
    ],
)
def test_view_names_the_declared_flag(tmp_path, capsys, args, line):
    pytest.importorskip("rerun", reason="view needs the [view] extra (rerun-sdk)")
    code, got = _error_line(capsys, ["view", str(tmp_path), "--episode", "episode_000", "-q", *args])
    assert code == 2 and got == f"huron-data: error: {line}", got
