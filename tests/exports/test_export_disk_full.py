"""A full disk under the Foxglove export and ``view -o``: one ``DiskFullError`` line through the CLI (exit 1, no
traceback, naming the path), nothing half-written left or listed, what finished kept, and a rerun after freeing
space completes with what a run on a roomy disk gives.

The disk is a small tmpfs, mounted as ``tests/format/test_commit_disk.py`` does (mounting needs root: skipped
with the reason elsewhere). The CLI runs in a child process, so that everything it prints is seen: the Rust
writers of both (foxglove-sdk, Rerun) report a failed write through Python's logging and straight to file
descriptor 2.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from huron_data.format.io import is_leftover_temp

REPO = Path(__file__).resolve().parents[2]
EPISODES = ("episode_000", "episode_001")

needs_rerun = pytest.mark.skipif(
    importlib.util.find_spec("rerun") is None,
    reason="the view tests need the [view] extra: pip install 'huron-data[view]'",
)


def huron_data(*args: object) -> subprocess.CompletedProcess[str]:
    """The command line in a child process (this source tree), as a user runs it."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run(
        [sys.executable, "-m", "cli.main", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=REPO,
        env=env,
        timeout=300,
    )


def disk_full_line(done: subprocess.CompletedProcess[str], disk: Path) -> str:
    """The one line a full disk gives: exit 1, no traceback, the path on the full disk, what to do."""
    assert "Traceback" not in done.stderr, done.stderr[-3000:]
    lines = [ln for ln in done.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, done.stderr[-3000:]
    line = lines[0]
    assert done.returncode == 1, (done.returncode, line)
    assert line.startswith("huron-data: error: no space left on the device writing "), line
    assert str(disk) in line and "needed" in line and "free" in line and "re-run" in line, line
    return line


def hidden_leftovers(root: Path) -> list[str]:
    """Temporary files of atomic writes and staging, below ``root``."""
    return [p.relative_to(root).as_posix() for p in root.rglob("*") if is_leftover_temp(p.name) or p.name == ".staging"]


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> Path:
    """A synthetic world of two 6 s episodes (about 2 MB of images each), converted."""
    from huron_data.convert import convert
    from huron_data.sim.synth import synthesize

    base = tmp_path_factory.mktemp("disk_full_world")
    bags = synthesize(base / "recordings", episodes=2, minutes=0.1, seed=0, fmt="ros1", workers=1, progress=False)
    root = base / "ds"
    assert convert(bags, str(root), workers=1, progress=False).ok
    return root


# --------------------------------------------------------------------------- the Foxglove export


@pytest.fixture(scope="module")
def foxglove_roomy(world, tmp_path_factory) -> Path:
    """The export on a roomy disk: what the export on a full one must give once there is space."""
    pytest.importorskip("foxglove", reason="the foxglove export needs the [foxglove] extra")
    out = tmp_path_factory.mktemp("foxglove_roomy") / "fox"
    done = huron_data("export", world, "--format", "foxglove", "-o", out, "-q")
    assert done.returncode == 0, done.stderr
    return out


def test_foxglove_export_onto_a_full_disk(world, foxglove_roomy, small_disk):
    sizes = {e: (foxglove_roomy / f"{e}.mcap").stat().st_size for e in EPISODES}
    # room for the first episode's file and half of the second's
    disk = small_disk(sizes[EPISODES[0]] + sizes[EPISODES[1]] // 2 + 64 * 1024)
    out = disk.path / "fox"
    line = disk_full_line(huron_data("export", world, "--format", "foxglove", "-o", out, "-q"), disk.path)
    assert f"episode '{EPISODES[1]}' of the foxglove export" in line and f"{EPISODES[1]}.mcap" in line, line
    # what finished is kept and listed; nothing half-written is there or listed
    marker = json.loads((out / "huron_export.json").read_text())
    assert marker["status"] == "incomplete" and list(marker["episodes"]) == [EPISODES[0]], marker
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == [
        f"{EPISODES[0]}.mcap",
        "huron_export.json",
    ]
    assert (out / f"{EPISODES[0]}.mcap").read_bytes() == (foxglove_roomy / f"{EPISODES[0]}.mcap").read_bytes()
    assert marker["episodes"][EPISODES[0]]["bytes"] == sizes[EPISODES[0]]
    assert hidden_leftovers(out) == []

    disk.grow(sum(sizes.values()) * 3)
    done = huron_data("export", world, "--format", "foxglove", "-o", out, "-q")
    assert done.returncode == 0, done.stderr
    assert "1 written, 1 unchanged" in done.stdout, done.stdout
    marker = json.loads((out / "huron_export.json").read_text())
    assert marker["status"] == "complete" and sorted(marker["episodes"]) == list(EPISODES)
    for name in (*(f"{e}.mcap" for e in EPISODES), "layout.json"):
        assert (out / name).read_bytes() == (foxglove_roomy / name).read_bytes(), name
    readme = (foxglove_roomy / "README.md").read_text().replace(str(foxglove_roomy), str(out))
    assert (out / "README.md").read_text() == readme  # the same, but for where it is
    assert hidden_leftovers(out) == []


def test_foxglove_export_onto_a_disk_full_from_the_start(world, foxglove_roomy, small_disk):
    """No episode fits: the marker lists none, no file is there; the rerun writes both."""
    disk = small_disk(256 * 1024)
    out = disk.path / "fox"
    disk_full_line(huron_data("export", world, "--format", "foxglove", "-o", out, "-q"), disk.path)
    marker = json.loads((out / "huron_export.json").read_text())
    assert marker["status"] == "incomplete" and marker["episodes"] == {}
    assert not list(out.glob("*.mcap")) and hidden_leftovers(out) == []
    disk.grow(16 * 1024 * 1024)
    done = huron_data("export", world, "--format", "foxglove", "-o", out, "-q")
    assert done.returncode == 0 and "2 written, 0 unchanged" in done.stdout, done.stdout + done.stderr
    assert json.loads((out / "huron_export.json").read_text())["status"] == "complete"


# --------------------------------------------------------------------------- view -o


def rrd_tables(path: Path) -> dict[str, object]:
    from rerun.chunk import RrdReader

    store = RrdReader(path).stream().collect()
    return {"t_ns": store.reader(index="t_ns").to_arrow_table(), "static": store.reader(index=None).to_arrow_table()}


@pytest.fixture(scope="module")
def view_roomy(world, tmp_path_factory) -> Path:
    """Both recordings saved on a roomy disk."""
    out = tmp_path_factory.mktemp("view_roomy") / "recordings"
    done = huron_data("view", world, *(a for e in EPISODES for a in ("--episode", e)), "-o", out, "-q")
    assert done.returncode == 0, done.stderr
    return out


@needs_rerun
def test_view_to_a_file_on_a_full_disk(world, view_roomy, small_disk):
    size = (view_roomy / f"{EPISODES[0]}.rrd").stat().st_size
    disk = small_disk(size // 2)
    target = disk.path / "episode.rrd"
    line = disk_full_line(huron_data("view", world, "--episode", EPISODES[0], "-o", target, "-q"), disk.path)
    assert f"the recording of episode '{EPISODES[0]}'" in line and str(target) in line, line
    assert list(disk.path.iterdir()) == []  # no partial file, no temporary one
    disk.grow(size * 3)
    done = huron_data("view", world, "--episode", EPISODES[0], "-o", target, "-q")
    assert done.returncode == 0 and f"wrote {target}" in done.stdout, done.stdout + done.stderr
    assert sorted(p.name for p in disk.path.iterdir()) == ["episode.rrd"]
    got, expected = rrd_tables(target), rrd_tables(view_roomy / f"{EPISODES[0]}.rrd")
    assert all(got[k].equals(expected[k]) for k in expected)


@needs_rerun
def test_view_to_a_directory_on_a_full_disk_keeps_what_finished(world, view_roomy, small_disk):
    sizes = [(view_roomy / f"{e}.rrd").stat().st_size for e in EPISODES]
    disk = small_disk(sizes[0] + sizes[1] // 2)
    out = disk.path / "recordings"
    args = [a for e in EPISODES for a in ("--episode", e)]
    line = disk_full_line(huron_data("view", world, *args, "-o", out, "-q"), disk.path)
    assert f"the recording of episode '{EPISODES[1]}'" in line, line
    assert sorted(p.name for p in out.iterdir()) == [f"{EPISODES[0]}.rrd"]  # the first is whole, kept
    got, expected = rrd_tables(out / f"{EPISODES[0]}.rrd"), rrd_tables(view_roomy / f"{EPISODES[0]}.rrd")
    assert all(got[k].equals(expected[k]) for k in expected)
    disk.grow(sum(sizes) * 3)
    done = huron_data("view", world, *args, "-o", out, "-q")
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in out.iterdir()) == [f"{e}.rrd" for e in EPISODES]
    for e in EPISODES:
        got, expected = rrd_tables(out / f"{e}.rrd"), rrd_tables(view_roomy / f"{e}.rrd")
        assert all(got[k].equals(expected[k]) for k in expected), e
