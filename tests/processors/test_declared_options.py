"""Options declared once: the processor commands' flags, defaults, choices and bounds are their options classes'.

Each command is built from its class's declarations (``cli/options.py``); these tests hold the two against each
other, and check that a bad value, whether click or the class refuses it, is one line naming the declared flag.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click
import pytest

from cli import cmd_chain, cmd_graph, cmd_pedestrians, cmd_tags
from cli.main import main
from cli.options import build, defaults_of, flag_for
from huron_data.options import declared_options
from huron_data.processors.chain.options import ChainOptions
from huron_data.processors.graph import GraphOptions
from huron_data.processors.pedestrians.options import PedestriansOptions
from huron_data.processors.tags.options import TagsOptions
from huron_data.processors.tags.table import Detections
from huron_data.stage import OptionError

COMMANDS: dict[str, tuple[click.Command, type]] = {
    "pedestrians": (cmd_pedestrians.command, PedestriansOptions),
    "tags": (cmd_tags.command, TagsOptions),
    "chain": (cmd_chain.command, ChainOptions),
    "graph": (cmd_graph.command, GraphOptions),
}

# the command-line surface as it was before the flags were generated: each command's defaults and the flags
# whose name is not the field's
SURFACE = {
    "tags": (
        {"camera": "fisheye", "family": "apriltag_36h11", "tag_size": (), "frame_step": 1, "upsample": 1},
        {"tag_size": "--tag-size", "max_reprojection_px": "--max-reprojection", "episodes": "--episode"},
    ),
    "chain": (
        {
            "nm": 18,
            "rate": 3.0,
            "camera": "spherical",
            "detections": "auto",
            "laps": False,
            "max_range_m": 6.0,
            "average": True,
            "max_tilt_deg": 8.0,
            "materialize": 1,
            "seed": 0,
            "workers": 1,
        },
        {"max_range_m": "--max-range", "max_tilt_deg": "--max-tilt", "average": "--no-average"},
    ),
    "graph": (
        {"fps": 0.5, "camera": "spherical", "detections": "auto", "episodes": (), "export_dir": None, "force": False},
        {"export_dir": "--export-images", "episodes": "--episode"},
    ),
    "pedestrians": (
        {"detector": "fused", "camera": "spherical", "camera_detector": "ssdlite", "frame_step": 1},
        {"score_threshold": "--score", "camera_gate_m": "--camera-gate", "episodes": "--episode"},
    ),
}


@pytest.mark.parametrize("name", list(COMMANDS))
def test_the_command_defaults_are_the_options_class_defaults(name):
    command, cls = COMMANDS[name]
    given = defaults_of(command)
    declared = list(declared_options(cls))
    assert len(declared) >= 5
    for d in declared:
        # a repeated flag gives () for "not given", which keeps the class default
        assert given[d.name] == (() if d.spec.multiple else d.default), d.name
        assert flag_for(command, d.name).split("/")[-1] == d.flag, d.name  # "-j/--workers": the long flag last
        if d.choices is not None:
            (param,) = [p for p in command.params if p.name == d.name]
            assert isinstance(param.type, click.Choice) and list(param.type.choices) == list(d.choices.values())
    defaults, flags = SURFACE[name]
    assert {k: given[k] for k in defaults} == defaults
    assert {k: flag_for(command, k) for k in flags} == flags


@pytest.mark.parametrize("name", list(COMMANDS))
def test_options_built_from_no_flags_are_the_class_defaults(name):
    command, cls = COMMANDS[name]
    given = dict(defaults_of(command))
    fixed: dict[str, Any] = {"tag_size": 0.2} if cls is TagsOptions else {}  # the one option without a default
    given.pop("tag_size", None)
    built = build(cls, given, **fixed)
    assert built == cls(**fixed) and built.key == cls(**fixed).key and built.to_json() == cls(**fixed).to_json()


def test_chain_and_graph_share_the_declared_detections():
    for cls in (ChainOptions, GraphOptions):
        (d,) = [d for d in declared_options(cls) if d.name == "detections"]
        assert d.choices is Detections and d.default is Detections.AUTO and d.flag == "--detections"
        assert "recorded (the ar_detections topic)" in d.spec.help
    assert Detections.values() == ("auto", "recorded", "image", "both")
    options = ChainOptions(detections="image")
    assert options.detections is Detections.IMAGE and options.to_json()["detections"] == "image"
    assert ChainOptions(detections="image").key == ChainOptions(detections=Detections.IMAGE).key


def _error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    return int(exit_.value.code or 0), capsys.readouterr().err


@pytest.mark.parametrize(
    ("name", "args", "message"),
    [
        ("pedestrians", ["--score", "2"], "huron-data: error: --score: must be a score in [0, 1], got 2.0"),
        ("pedestrians", ["--camera-gate", "-1"], "Invalid value for '--camera-gate': -1.0 is not in the range x>=0.0"),
        ("tags", ["--tag-size", "5=0"], "huron-data: error: --tag-size: tag 5: the edge must be > 0 m, got 0.0"),
        ("tags", ["--tag-size", "-0.1"], "huron-data: error: --tag-size: must be an edge length > 0 m, got -0.1"),
        ("tags", [], "Missing option '--tag-size'"),
        ("tags", ["--tag-size", "0.2", "--upsample", "9"], "Invalid value for '--upsample': 9 is not in the range"),
        ("tags", ["--tag-size", "0.2", "--family", "x"], "huron-data: error: --family: unknown tag family 'x'"),
        (
            "chain",
            ["--max-range", "0.1"],
            "huron-data: error: --max-range: must be greater than min_range_m (0.3 m), got 0.1",
        ),
        ("chain", ["--detections", "bogus"], "Invalid value for '--detections': 'bogus' is not one of 'auto', "),
        ("chain", ["--nm", "1001"], "Invalid value for '--nm': 1001 is not in the range 0<=x<=1000"),
        ("graph", ["--fps", "0"], "Invalid value for '--fps': 0.0 is not in the range x>0.0"),
        ("graph", ["--detections", "x"], "Invalid value for '--detections': 'x' is not one of 'auto', "),
    ],
)
def test_a_bad_value_is_one_line_naming_the_declared_flag(name, args, message, tmp_path, capsys):
    code, err = _error([name, str(tmp_path), *args, "--no-progress"], capsys)
    assert code == 2 and message in err, err
    assert "Traceback" not in err


def test_an_export_directory_that_is_a_file_names_its_flag(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("")
    code, err = _error(["graph", str(tmp_path), "--export-images", str(afile), "--no-progress"], capsys)
    assert code == 2 and f"huron-data: error: --export-images: {afile} is a file, not a directory" in err
    with pytest.raises(OptionError, match=r"GraphOptions\.export_dir: .* is a file, not a directory"):
        GraphOptions(export_dir=str(afile))
    assert GraphOptions(export_dir=str(Path(tmp_path) / "new")).export_dir == str(tmp_path / "new")
