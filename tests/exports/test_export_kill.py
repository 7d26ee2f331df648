"""Kill -9 at every commit point of the exports (LeRobot, GNM, Foxglove) and of ``view -o`` (a ``.rrd`` file, a
directory of them), then check that the output is the old one, the new one, or says it is incomplete, and that a
rerun heals, reusing exactly the episodes the killed run's marker lists (and no other).

As in ``tests/test_kill.py``: each writer runs once with ``HURON_DATA_FAULT=log:...`` to count its commit
renames (N), then for every K = 1..N again, in a fresh copy of the old output, with ``HURON_DATA_FAULT=rename:K``
(SIGKILL right before the K-th rename). What the kill left must read as the old output or the new one (the
LeRobot export: its marker ``complete`` over the old or the new files, or ``incomplete`` over parts each of which
is whole, old or new; GNM and Foxglove: every episode the marker lists has its new files; a recording: the old
file byte for byte, or the new recording), and a rerun must give what a clean run gives (files equal; the marker
apart from times; recordings by their content), skip as unchanged the episodes the killed run had listed, and
leave no temporary file or staging behind.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import multiprocessing
import os
import shutil
import signal
from pathlib import Path
from typing import Any

import pyarrow as pa
import pytest

from huron_data.exports.gnm import GNM, GnmExportOptions, GnmExportReport, run_export_gnm
from huron_data.exports.lerobot import LeRobotExportOptions, run_export_lerobot
from huron_data.exports.target import run_export
from huron_data.format.io import FAULT_ENV, held_temp_beside, is_leftover_temp, remove_dead_temps
from tests.conftest import DATA
from tests.snapshots import leftovers, snapshot

PARTS = ("meta", "data", "videos", "README.md")  # what a LeRobot export replaces, each as a whole
EPISODES = ("episode_000", "episode_001")

needs_rerun = pytest.mark.skipif(
    importlib.util.find_spec("rerun") is None,
    reason="the view tests need the [view] extra: pip install 'huron-data[view]'",
)


# --------------------------------------------------------------------------- the writers, here or in a child


def run_writer(writer: str, source: str, out: str) -> Any:
    """One run of ``writer``: here (the rerun, which must heal and complete) or in a child that a fault kills."""
    if writer == "lerobot":
        return run_export_lerobot(source, LeRobotExportOptions(out=Path(out)), progress=False)
    if writer == "lerobot_old":  # an earlier export with other options: the old state of "over" runs
        return run_export_lerobot(source, LeRobotExportOptions(out=Path(out), fps=5), progress=False)
    if writer in ("gnm", "gnm_old", "gnm_listed"):  # the old one samples at 2 Hz
        options = GnmExportOptions(out=Path(out), min_length=5, rate=2.0 if writer == "gnm_old" else None)
        if writer == "gnm_listed":  # each episode listed as it is done, not once 64 MB of them are
            target = dataclasses.replace(GNM, flush_bytes=0)
            return run_export(target, source, options, GnmExportReport(Path()), progress=False)
        return run_export_gnm(source, options, progress=False)
    if writer in ("foxglove", "foxglove_old"):  # the old one draws shorter trails
        from huron_data.exports.foxglove import FoxgloveExportOptions, run_export_foxglove

        trail = 1.0 if writer == "foxglove_old" else 2.0
        options = FoxgloveExportOptions(out=Path(out), end_s=3.0, trail_s=trail)
        return run_export_foxglove(source, options, progress=False)
    from huron_data.viewers.rerun import ViewOptions, run_view

    if writer in ("view_file", "view_dir"):
        episodes = EPISODES[:1] if writer == "view_file" else EPISODES
        report = run_view(source, ViewOptions(episodes=episodes, sink="save", out=Path(out)), progress=False)
    else:  # the old recordings: the first second only
        episodes = EPISODES[:1] if writer == "view_file_old" else EPISODES
        report = run_view(source, ViewOptions(episodes=episodes, sink="save", out=Path(out), end_s=1.0), progress=False)
    report.raise_for_failures()
    return report


def _child(writer: str, source: str, out: str, fault: str) -> None:
    os.environ[FAULT_ENV] = fault  # read at the child's first commit
    run_writer(writer, source, out)


# children are forked from a server that imported the writers once: a kill costs no start-up
_SERVER = multiprocessing.get_context("forkserver")
_SERVER.set_forkserver_preload([__name__])


def run_with_fault(writer: str, source: Path, out: Path, fault: str) -> int | None:
    """Run ``writer`` in a child process with ``HURON_DATA_FAULT=fault``; its exit code (-9: killed)."""
    child = _SERVER.Process(target=_child, args=(writer, str(source), str(out), fault))
    child.start()
    child.join(300)
    assert child.exitcode in (0, -signal.SIGKILL), f"{writer} with {fault}: exit code {child.exitcode}"
    return child.exitcode


def commits(writer: str, source: Path, out: Path, log: Path) -> list[str]:
    """The commit points of one clean run of ``writer`` (their targets, in order)."""
    log.unlink(missing_ok=True)
    assert run_with_fault(writer, source, out, f"log:{log}") == 0
    return [line.split(" ", 2)[2] for line in log.read_text().splitlines()]


# --------------------------------------------------------------------------- snapshots


def part(state: dict[str, Any], name: str) -> dict[str, Any]:
    return {k: v for k, v in state.items() if k == name or k.startswith(name + "/")}


def rrd_content(path: Path) -> dict[str, pa.Table]:
    """A recording as Rerun's own loader reads it: every row on the timeline and every static row (a rerun of
    the same view gives the same tables; the file's bytes differ: chunk and row ids)."""
    from rerun.chunk import RrdReader

    store = RrdReader(path).stream().collect()
    return {
        "t_ns": store.reader(index="t_ns").to_arrow_table(),
        "static": store.reader(index=None).to_arrow_table(),
    }


def same_recording(path: Path, expected: dict[str, pa.Table]) -> bool:
    got = rrd_content(path)
    return all(got[k].equals(expected[k]) for k in expected)


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def lerobot_source(tmp_path_factory) -> Path:
    """The RLDS fixture converted: 3 episodes of 20-22 steps, a fisheye camera."""
    from huron_data.convert import convert

    root = tmp_path_factory.mktemp("kill_lerobot_source") / "ds"
    assert convert([DATA / "rlds"], root, profile="oxe_sac_son", progress=False).ok
    return root


@pytest.fixture(scope="module")
def lerobot_old(lerobot_source, tmp_path_factory) -> Path:
    """An earlier export into the same directory, made with other options (5 fps)."""
    out = tmp_path_factory.mktemp("kill_lerobot_old") / "out"
    run_writer("lerobot_old", str(lerobot_source), str(out))
    return out


@pytest.fixture(scope="module")
def view_source(tmp_path_factory) -> Path:
    """A synthetic world of two 6 s episodes, converted."""
    from huron_data.convert import convert
    from huron_data.sim.synth import synthesize

    base = tmp_path_factory.mktemp("kill_view_world")
    bags = synthesize(base / "recordings", episodes=2, minutes=0.1, seed=0, fmt="ros1", workers=1, progress=False)
    root = base / "ds"
    assert convert(bags, str(root), image_sizes={"spherical": (128, 64)}, workers=1, progress=False).ok
    return root


# --------------------------------------------------------------------------- the LeRobot export


def check_lerobot_old_or_new(out: Path, old: dict[str, Any], new: dict[str, Any]) -> str:
    """What a kill left is the old export, the new one, or says it is incomplete over whole parts; which."""
    now = snapshot(out)
    marker = out / "huron_export.json"
    if not marker.is_file():
        assert now == {} and old == {}, sorted(now)  # a new export killed before its first marker
        return "nothing yet"
    status = json.loads(marker.read_text())["status"]
    if status == "complete":
        assert now in (old, new), "a marker that says complete over neither the old export nor the new one"
        return "old" if now == old else "new"
    assert status == "incomplete", status
    for name in PARTS:  # each part whole: the old one or the new one (absent only where there was none)
        assert part(now, name) in (part(old, name), part(new, name)), f"{name} is neither old nor new"
    return "incomplete"


def listed(out: Path, options_key: str) -> list[str]:
    """The episodes the marker at ``out`` lists as written with the options of key ``options_key``."""
    marker = out / "huron_export.json"
    if not marker.is_file():
        return []
    doc = json.loads(marker.read_text())
    return sorted(e for e, entry in doc.get("episodes", {}).items() if entry.get("options_key") == options_key)


@pytest.mark.parametrize("start", ["new", "over"])
def test_lerobot_export_killed_at_every_commit_then_rerun(start, lerobot_source, lerobot_old, tmp_path):
    out = tmp_path / "out"

    def prepare() -> None:
        shutil.rmtree(out, ignore_errors=True)
        if start == "over":
            shutil.copytree(lerobot_old, out)

    prepare()
    old = snapshot(out)
    points = commits("lerobot", lerobot_source, out, tmp_path / "commits.log")
    new = snapshot(out)
    key = new["huron_export.json"]["options_key"]
    assert new != old and not leftovers(out)
    # the marker; per episode its piece (.cache/<episode>) and the marker listing it; meta, data, videos, the
    # card; the marker
    assert len(points) == 12, points
    assert points[0] == points[-1] == str(out / "huron_export.json")
    assert [Path(p).parent.name for p in points[1:7:2]] == [".cache"] * 3, points
    assert points[2:8:2] == [str(out / "huron_export.json")] * 3, points
    assert [Path(p).name for p in points[7:11]] == ["meta", "data", "videos", "README.md"], points

    seen = []
    for k in range(1, len(points) + 1):
        prepare()
        assert run_with_fault("lerobot", lerobot_source, out, f"rename:{k}") == -signal.SIGKILL, f"no commit {k}"
        seen.append(check_lerobot_old_or_new(out, old, new))
        kept = listed(out, key)
        assert len(kept) == sum(2 * j + 3 <= k - 1 for j in range(3)), (k, kept)  # a marker commit each
        report = run_writer("lerobot", str(lerobot_source), str(out))
        assert sorted(r.episode_id for r in report.unchanged) == kept, f"kill at commit {k}"
        assert report.reused == len(kept) and len(report.done) == 3 - len(kept)
        got = snapshot(out)
        assert got == new, f"the rerun after a kill at commit {k} of {len(points)} differs: " + ", ".join(
            sorted(r for r in got.keys() | new.keys() if got.get(r) != new.get(r))
        )
        assert not leftovers(out), f"kill at commit {k}: {leftovers(out)}"
    first = "old" if start == "over" else "nothing yet"
    assert seen == [first] + ["incomplete"] * (len(points) - 1), seen


def test_a_killed_marker_write_does_not_make_the_rerun_refuse_the_directory(lerobot_source, tmp_path):
    """The issue as it was found: killed at its first marker write, the output holds only the lock and
    ``.huron_export.json.*.tmp``; the rerun takes it as its own, removes the file and completes."""
    out = tmp_path / "out"
    assert run_with_fault("lerobot", lerobot_source, out, "rename:1") == -signal.SIGKILL
    assert [p.name for p in out.iterdir() if is_leftover_temp(p.name)], sorted(p.name for p in out.iterdir())
    report = run_writer("lerobot", str(lerobot_source), str(out))
    assert report.summary["episodes"] == 3 and not leftovers(out)
    assert json.loads((out / "huron_export.json").read_text())["status"] == "complete"


# --------------------------------------------------------------------------- GNM and Foxglove: resume after a kill


def episode_files(writer: str, state: dict[str, Any], marker: dict[str, Any], episode: str) -> dict[str, Any]:
    """The files of ``episode`` in a snapshot, as ``marker`` lists them (GNM: its segment folders, Foxglove: its
    MCAP)."""
    if writer == "foxglove":
        return {k: v for k, v in state.items() if k == f"{episode}.mcap"}
    folders = marker["episodes"][episode]["segments"]
    return {k: v for k, v in state.items() if k.split("/")[0] in folders}


def check_listed_are_new(writer: str, out: Path, old: dict[str, Any], new: dict[str, Any], key: str) -> str:
    """What a kill left: no marker (a new export killed at its first commit), a complete marker over the old or the
    new export, or an incomplete one whose listed episodes have their new files; which."""
    now = snapshot(out)
    if not (out / "huron_export.json").is_file():
        assert now == {} and old == {}, sorted(now)
        return "nothing yet"
    marker = json.loads((out / "huron_export.json").read_text())
    if marker["status"] == "complete":
        assert now in (old, new), "a marker that says complete over neither the old export nor the new one"
        return "old" if now == old else "new"
    for episode in listed(out, key):
        assert episode_files(writer, now, marker, episode) == episode_files(writer, new, marker, episode), episode
    return "incomplete"


@pytest.mark.parametrize("start", ["new", "over"])
@pytest.mark.parametrize("writer", ["gnm", "gnm_listed", "foxglove"])
def test_export_killed_at_every_commit_then_rerun_reuses_what_the_marker_lists(writer, start, view_source, tmp_path):
    """``gnm`` lists its (small) episodes in the final marker only (they are durable once the finish flushed
    them); ``gnm_listed`` and Foxglove list each episode as soon as it is done."""
    if writer == "foxglove":
        pytest.importorskip("foxglove", reason="the foxglove export needs the [foxglove] extra")
    out = tmp_path / "out"
    old_export = tmp_path / "old"
    if start == "over":
        run_writer(f"{writer.split('_')[0]}_old", str(view_source), str(old_export))

    def prepare() -> None:
        shutil.rmtree(out, ignore_errors=True)
        if start == "over":
            shutil.copytree(old_export, out)

    prepare()
    old = snapshot(out)
    points = commits(writer, view_source, out, tmp_path / "commits.log")
    new = snapshot(out)
    key = new["huron_export.json"]["options_key"]
    marker_commits = [i for i, p in enumerate(points, 1) if p == str(out / "huron_export.json")]
    assert new != old and not leftovers(out) and marker_commits[0] == 1 and marker_commits[-1] == len(points)
    listed_mid_run = 0 if writer == "gnm" else len(EPISODES)  # one marker an episode, besides the first and last
    assert len(marker_commits) == 2 + listed_mid_run, points

    seen = []
    for k in range(1, len(points) + 1):
        prepare()
        assert run_with_fault(writer, view_source, out, f"rename:{k}") == -signal.SIGKILL, f"no commit {k}"
        seen.append(check_listed_are_new(writer, out, old, new, key))
        kept = listed(out, key)
        assert len(kept) == sum(1 for c in marker_commits[1:-1] if c < k), (k, kept)
        report = run_writer(writer, str(view_source), str(out))
        assert sorted(r.episode_id for r in report.unchanged) == kept, f"{writer}: kill at commit {k}"
        assert sorted(r.episode_id for r in report.done) == sorted(set(EPISODES) - set(kept))
        got = snapshot(out)
        assert got == new, f"{writer}: the rerun after a kill at commit {k} of {len(points)} differs: " + ", ".join(
            sorted(r for r in got.keys() | new.keys() if got.get(r) != new.get(r))
        )
        assert not leftovers(out), f"{writer}: kill at commit {k}: {leftovers(out)}"
    first = "old" if start == "over" else "nothing yet"
    assert seen == [first] + ["incomplete"] * (len(points) - 1), seen


# --------------------------------------------------------------------------- view -o


@needs_rerun
@pytest.mark.parametrize("writer,start", [("view_file", "new"), ("view_file", "over"), ("view_dir", "over")])
def test_view_killed_at_every_commit_then_rerun(writer, start, view_source, tmp_path):
    target = tmp_path / ("recording.rrd" if writer == "view_file" else "recordings")
    files = [target] if writer == "view_file" else [target / f"{e}.rrd" for e in EPISODES]
    old_target = tmp_path / "old" / target.name
    old: dict[Path, bytes] = {}  # the recordings there before, byte for byte
    if start == "over":
        old_target.parent.mkdir()
        run_writer(f"{writer}_old", str(view_source), str(old_target))
        for f in files:
            old[f] = (old_target if writer == "view_file" else old_target / f.name).read_bytes()

    def prepare() -> None:
        if target.is_dir():
            shutil.rmtree(target)
        target.unlink(missing_ok=True)
        for p in tmp_path.glob(f".{target.name}.*"):
            p.unlink()
        if start == "over":
            if writer == "view_file":
                shutil.copyfile(old_target, target)
            else:
                shutil.copytree(old_target, target)

    prepare()
    points = commits(writer, view_source, target, tmp_path / "commits.log")
    assert points == [str(f) for f in files], points  # one commit a recording: its rename into place
    new = {f: rrd_content(f) for f in files}
    where = target.parent if writer == "view_file" else target
    assert not leftovers(where)

    for k in range(1, len(points) + 1):
        prepare()
        assert run_with_fault(writer, view_source, target, f"rename:{k}") == -signal.SIGKILL, f"no commit {k}"
        for i, f in enumerate(files):  # those committed before the kill are new, the others old (or absent)
            if i < k - 1:
                assert same_recording(f, new[f]), f"{f.name}: committed before the kill at {k}, but not the new one"
            elif f in old:
                assert f.read_bytes() == old[f], f"{f.name}: not the old recording after a kill at {k}"
            else:
                assert not f.exists(), f"{f.name}: there before its commit"
        assert leftovers(where), "the kill came before a commit: its temporary file is there"
        run_writer(writer, str(view_source), str(target))
        for f in files:
            assert same_recording(f, new[f]), f"the rerun after a kill at commit {k}: {f.name} differs"
        assert not leftovers(where), f"kill at commit {k}: {leftovers(where)}"


def test_a_live_writers_temporary_file_is_not_taken_for_a_leftover(tmp_path):
    """``remove_dead_temps`` removes what killed writers of a file left and never a live writer's file."""
    target = tmp_path / "recording.rrd"
    dead = tmp_path / ".recording.rrd.abc123.tmp"
    dead.write_bytes(b"killed")
    other = tmp_path / ".other.rrd.abc123.tmp"  # another file's: not this target's business
    other.write_bytes(b"x")
    with held_temp_beside(target) as live:
        live.write_bytes(b"being written")
        assert is_leftover_temp(live.name) and live.name.startswith(".recording.rrd.")
        assert remove_dead_temps(target) == [dead.name]
        assert live.read_bytes() == b"being written"
    assert remove_dead_temps(target) == [live.name]  # its writer let go of it without a commit
    assert sorted(p.name for p in tmp_path.iterdir()) == [other.name]
    with pytest.raises(RuntimeError), held_temp_beside(target) as failed:
        raise RuntimeError("a write that failed")
    assert not failed.exists()
