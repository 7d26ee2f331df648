"""Bad arguments are one clear line, never a traceback, a hang or a silent exit 0 (issue 11, items 7 and 8)."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

from huron_data.convert import ConvertOptions, convert
from huron_data.errors import UsageError
from huron_data.processors.graph import GraphOptions, run_graph
from huron_data.readers import open_recording
from huron_data.stage import OptionError
from tests.bagfactory import BagSpec, write_ros1_bag


def huron(*args: object, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    """The command line as a user runs it (the installed package), from ``cwd``."""
    return subprocess.run(
        [sys.executable, "-m", "cli.main", *map(str, args)], cwd=cwd, capture_output=True, text=True, timeout=timeout
    )


def one_line(done: subprocess.CompletedProcess, *needles: str) -> str:
    assert "Traceback" not in done.stderr, done.stderr
    lines = [ln for ln in done.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, done.stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    return write_ros1_bag(tmp_path_factory.mktemp("bad_args") / "run.bag", BagSpec(duration_s=2))


@pytest.fixture(scope="module")
def dataset(bag) -> Path:
    root = bag.parent / "ds"
    assert convert([bag], root, progress=False).ok
    return root


# ----------------------------------------------------------------- training-size copies


@pytest.mark.parametrize("size", [(0, 0), (100_000, 100_000), (4, 4)])
def test_image_sizes_out_of_bounds_are_option_errors(bag, size):
    with pytest.raises(OptionError, match=r"ConvertOptions\.image_sizes: the size of 'spherical' must be"):
        ConvertOptions(inputs=(str(bag),), image_sizes={"spherical": size})


def test_image_size_on_the_command_line(bag, tmp_path):
    done = huron("convert", bag, "-o", tmp_path / "ds", "-q", "--image-size", "spherical=100000x100000", cwd=tmp_path)
    assert done.returncode == 2
    one_line(done, "--image-size: the size of 'spherical' must be from 8 to 8192 pixels a side", "100000x100000")
    assert not (tmp_path / "ds").exists()


# ----------------------------------------------------------------- outputs


@pytest.mark.parametrize("where", ["file", "/proc", "/sys"])
def test_output_under_a_file_or_a_virtual_file_system(bag, tmp_path, where):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    out = blocker / "ds" if where == "file" else Path(where) / "huron_ds"
    done = huron("convert", bag, "-o", out, "-q", cwd=tmp_path)
    assert done.returncode == 2
    expected = (
        f"lies under {blocker}, which is a file" if where == "file" else f"is under {where}, a virtual file system"
    )
    one_line(done, f"huron-data: error: output {out} {expected}; choose")
    with pytest.raises(UsageError, match="choose"):
        convert([bag], out, progress=False)


def test_plot_output_under_a_file(dataset, tmp_path):
    (tmp_path / "a_file").write_text("x")
    done = huron("plot", dataset, "--episode", "run", "-o", tmp_path / "a_file" / "p.png", cwd=tmp_path)
    assert done.returncode == 2
    one_line(done, "plot output", "a_file/p.png: directory", "exists and is not a directory")


# ----------------------------------------------------------------- inputs


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_a_fifo_given_as_input_is_refused_not_opened(tmp_path):
    fifo = tmp_path / "pipe.bag"
    os.mkfifo(fifo)
    done = huron("convert", fifo, "-o", tmp_path / "ds", "-q", cwd=tmp_path, timeout=60)  # opening it would hang
    assert done.returncode == 2
    one_line(done, f"input {fifo} is a FIFO, not a recording file or directory")
    with pytest.raises(UsageError, match=r"is not a regular file or a directory \(a FIFO"):
        open_recording(fifo)


# ----------------------------------------------------------------- processors


def test_graph_with_a_camera_no_episode_has(dataset, tmp_path):
    with pytest.raises(
        OptionError, match=r"GraphOptions\.camera: no episode has camera 'bogus'; .*: spherical, fisheye"
    ):
        run_graph(dataset, GraphOptions(camera="bogus"), progress=False)
    done = huron("graph", dataset, "--camera", "bogus", cwd=tmp_path)
    assert done.returncode == 2
    one_line(done, "--camera: no episode has camera 'bogus'; the dataset's cameras: spherical, fisheye")


def test_a_score_above_one_is_refused(dataset, tmp_path):
    done = huron("pedestrians", dataset, "--detector", "hog", "--score", "5", cwd=tmp_path)
    assert done.returncode == 2
    one_line(done, "--score: must be a score in [0, 1], got 5.0")


def test_yolo_without_its_weights_or_package_stops_before_the_progress_bar(dataset, tmp_path):
    done = huron("pedestrians", dataset, "--detector", "yolo", "--weights", "missing.pt", cwd=tmp_path)
    assert done.returncode == 2
    one_line(done, "--weights: missing.pt: no such file")
    (tmp_path / "model.pt").write_bytes(b"not a model")
    done = huron("pedestrians", dataset, "--detector", "yolo", "--weights", "model.pt", cwd=tmp_path)
    if importlib.util.find_spec("ultralytics") is None:
        assert done.returncode == 2
        line = one_line(done, "--detector: 'yolo' needs ultralytics, which is not installed: `pip install ultralytics`")
        assert "%|" not in done.stderr and "\r" not in done.stderr and line.startswith("huron-data: error:")
