"""Outputs nothing can be written to, and options nothing uses, are one clear line before any work; a damaged MCAP
is the reader's usual damaged-input error (issue 20, item 10)."""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

import pytest

from cli.main import main
from tests.test_bad_arguments import bag, dataset  # noqa: F401  (the small converted dataset those tests use)

EPISODE = "run"  # the episode of the ``dataset`` fixture


def run_cli(capsys: pytest.CaptureFixture[str], *args: object) -> tuple[int, str]:
    """``huron-data ARGS`` in this process: its exit code and its one stderr line (asserted to be one, no trace)."""
    capsys.readouterr()
    with pytest.raises(SystemExit) as info:
        main([str(a) for a in args])
    code = info.value.code
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    return int(code or 0), lines[0]


@pytest.fixture
def a_file(tmp_path: Path) -> Path:
    path = tmp_path / "a_file"
    path.write_text("x")
    return path


@pytest.fixture(params=["under_a_file", "under_proc"])
def bad_dir(request: pytest.FixtureRequest, a_file: Path) -> tuple[Path, str]:
    """An output directory that cannot be made, and the line that says so."""
    if request.param == "under_a_file":
        out = a_file / "sub"
        return out, f"huron-data: error: output {out} lies under {a_file}, which is a file; choose another directory"
    out = Path("/proc/x")
    return out, f"huron-data: error: output {out} is under /proc, a virtual file system; choose a directory on a disk"


# ----------------------------------------------------------------- synth, simulate


def test_synth_output_cannot_be_made(capsys, bad_dir, a_file):
    out, expected = bad_dir
    code, line = run_cli(capsys, "synth", "-o", out, "--episodes", "1", "--minutes", "0.05", "--no-progress")
    assert code == 2 and line == expected, line
    assert a_file.read_text() == "x"


def test_simulate_output_cannot_be_made(capsys, bad_dir):
    out, expected = bad_dir
    code, line = run_cli(capsys, "simulate", "-o", out, "--scenarios", "2", "--steps", "2", "--no-progress")
    assert code == 2 and line == expected, line


# ----------------------------------------------------------------- export


def test_foxglove_export_output_cannot_be_made(capsys, dataset, bad_dir):  # noqa: F811
    out, expected = bad_dir
    code, line = run_cli(capsys, "export", dataset, "--format", "foxglove", "-o", out, "-q")
    assert code == 2 and line == expected, line


@pytest.mark.parametrize("fmt", ["lerobot", "foxglove"])
def test_image_size_is_refused_where_it_does_nothing(capsys, dataset, tmp_path, fmt):  # noqa: F811
    out = tmp_path / "export"
    code, line = run_cli(capsys, "export", dataset, "--format", fmt, "--image-size", "0x0", "-o", out, "-q")
    assert code == 2
    assert line.startswith("huron-data: error: --image-size 0x0: applies to --format gnm only; "), line
    assert line.endswith("; drop it") and "convert --image-size ROLE=WxH" in line, line
    assert not out.exists()


# ----------------------------------------------------------------- view


@pytest.mark.skipif(importlib.util.find_spec("rerun") is None, reason="view needs the [view] extra (rerun-sdk)")
def test_view_into_proc(capsys, dataset):  # noqa: F811
    code, line = run_cli(capsys, "view", dataset, "--episode", EPISODE, "-o", "/proc/x.rrd", "-q")
    assert code == 2
    assert line == (
        "huron-data: error: output /proc/x.rrd: directory /proc is under /proc, a virtual file system; "
        "choose a directory on a disk"
    ), line


@pytest.mark.skipif(importlib.util.find_spec("rerun") is None, reason="view needs the [view] extra (rerun-sdk)")
def test_view_saves_rrd_files_only(capsys, dataset, tmp_path):  # noqa: F811
    out = tmp_path / "x.txt"
    code, line = run_cli(capsys, "view", dataset, "--episode", EPISODE, "-o", out, "-q")
    assert code == 2
    assert line == (
        f"huron-data: error: -o/--output: {out} is not a .rrd file: a Rerun recording is saved as FILE.rrd; "
        "name it x.rrd, or give an existing directory"
    ), line
    assert not out.exists()


# ----------------------------------------------------------------- plot


def test_plot_to_a_file_type_matplotlib_cannot_write(capsys, dataset, tmp_path):  # noqa: F811
    out = tmp_path / "x.bag"
    code, line = run_cli(capsys, "plot", dataset, "--episode", EPISODE, "-o", out)
    assert code == 2
    assert line.startswith(
        f"huron-data: error: plot output {out}: .bag is not a picture format; name it .png, .pdf or .svg (or "
    ), line
    assert not out.exists()


# ----------------------------------------------------------------- a damaged MCAP


def test_mcap_with_zeroed_blocks_is_a_reader_error(capsys, realbags, tmp_path):
    source = next((realbags / "tilt_laser_ros2_mcap").glob("*.mcap"))
    damaged = tmp_path / "damaged.mcap"
    shutil.copyfile(source, damaged)
    data = bytearray(damaged.read_bytes())
    middle = len(data) // 2 // 4096 * 4096
    data[middle : middle + 8192] = bytes(8192)  # two 4 kB blocks: a chunk's record length becomes absurd
    damaged.write_bytes(bytes(data))
    code, line = run_cli(capsys, "convert", damaged, "-o", tmp_path / "ds", "-q")
    assert code == 1
    assert line.startswith(f"FAILED  damaged: {damaged}: MCAP messages could not be read (OverflowError: "), line
    assert line.endswith("the file is corrupt, try --recover"), line
    with pytest.raises(SystemExit) as info:  # and --recover keeps what its message indexes still reach
        main(["convert", str(damaged), "-o", str(tmp_path / "kept"), "-q", "--recover"])
    assert info.value.code == 0
    assert "Traceback" not in capsys.readouterr().err
