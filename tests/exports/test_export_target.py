"""The export stage every format shares (``huron_data.exports.target``), on real converted data for GNM, LeRobot
and Foxglove: one output check, resume per episode (a second run skips every unchanged episode; a changed, added
or lost episode is the only one written), one failure rule (a damaged episode fails, the others are exported, the
rerun after the repair writes only it), the marker (typed, read back; markers written before it), the workers'
guard, and what the command line prints.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import pytest

from huron_data.errors import DatasetBusyError, DatasetError, ProcessingError, UsageError
from huron_data.exports import get_exporter, get_target
from huron_data.exports.target import (
    CACHE_DIR,
    MARKER,
    UNCHANGED,
    EpisodeEntry,
    ExportMarker,
    check_export_output,
    run_piece,
)
from huron_data.format.reader import Dataset
from tests.snapshots import leftovers

EPISODES = ("episode_000", "episode_001", "episode_002")
FORMATS = ("gnm", "lerobot", "foxglove")
SIZES = {"fisheye": (160, 120), "spherical": (128, 64)}


def needs(fmt: str) -> None:
    if fmt == "foxglove":
        pytest.importorskip("foxglove", reason="the foxglove export needs the [foxglove] extra")


def options(fmt: str, out: Path, **fields: Any) -> Any:
    """Small, quick options of each format (GNM: segments of 5 samples; LeRobot: the fisheye; Foxglove: 3 s)."""
    _, cls = get_exporter(fmt)
    base: dict[str, Any] = {
        "gnm": {"min_length": 5},
        "lerobot": {"cameras": ("fisheye",)},
        "foxglove": {"end_s": 3.0},
    }[fmt]
    return cls(out=out, **{**base, **fields})


def export(fmt: str, root: Path, out: Path, **fields: Any) -> Any:
    run, _ = get_exporter(fmt)
    return run(root, options(fmt, out, **fields), progress=False)


def statuses(report: Any) -> list[tuple[str, str, str]]:
    return [(r.episode_id, r.status, r.reason if r.status == "skipped" else "") for r in report.results]


def episode_paths(fmt: str, out: Path, episode: str) -> list[Path]:
    """The files an episode's writer made: GNM its segment folders' files, LeRobot its piece, Foxglove its MCAP."""
    if fmt == "gnm":
        return sorted(p for d in out.glob(f"{episode}_*") if d.is_dir() for p in d.iterdir())
    if fmt == "lerobot":
        piece = out / CACHE_DIR / episode
        return sorted(piece.iterdir()) if piece.is_dir() else []
    return [out / f"{episode}.mcap"]


def stamps(fmt: str, out: Path) -> dict[str, dict[str, tuple[int, int]]]:
    """Per episode that has files, their (inode, mtime_ns): what a rewrite changes."""
    found = {e: [p for p in episode_paths(fmt, out, e) if p.exists()] for e in EPISODES}
    return {e: {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in paths} for e, paths in found.items() if paths}


def visible(out: Path, skip: tuple[str, ...] = ()) -> list[str]:
    """The files of an export a user sees (not its locks, staging or piece cache), by relative path."""
    names = [p.relative_to(out).as_posix() for p in sorted(out.rglob("*")) if p.is_file()]
    names = [n for n in names if not any(part.startswith(".") for part in n.split("/"))]
    return [n for n in names if not (skip and n.startswith(skip))]


def untimed_marker(out: Path) -> dict[str, Any]:
    """The marker without its times, the episodes' run lengths, the command and where the export and the dataset
    are."""
    m = json.loads((out / MARKER).read_text())
    for k in ("created_ns", "finished_ns", "command"):
        m.pop(k, None)
    m["options"].pop("out", None)
    m["source"].pop("dataset")
    for entry in m["episodes"].values():
        entry.pop("seconds")
    return m


def same_export(a: Path, b: Path, roots: tuple[Path, Path] | None = None, skip: tuple[str, ...] = ()) -> None:
    """Two exports hold the same files byte for byte (the text files but for where the export and its dataset
    are: ``roots``, the same dataset by default), and the same marker but for times."""
    ra, rb = roots or (None, None)
    names = visible(a, skip)
    assert names == visible(b, skip)
    for name in names:
        if name == MARKER:
            continue
        da, db = (a / name).read_bytes(), (b / name).read_bytes()
        if name.endswith((".md", ".yaml")):
            da, db = da.replace(str(a).encode(), b"OUT"), db.replace(str(b).encode(), b"OUT")
            if ra is not None and rb is not None:
                da, db = da.replace(str(ra.resolve()).encode(), b"DS"), db.replace(str(rb.resolve()).encode(), b"DS")
                da, db = da.replace(str(ra).encode(), b"DS"), db.replace(str(rb).encode(), b"DS")
        assert da == db, name
    assert untimed_marker(a) == untimed_marker(b)


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> dict[str, Path]:
    """Three synthetic episodes of 9 s, converted with training-size copies; their recordings."""
    from huron_data.convert import convert
    from huron_data.sim.synth import synthesize

    base = tmp_path_factory.mktemp("export_target_world")
    bags = synthesize(base / "recordings", episodes=3, minutes=0.15, seed=2, fmt="ros1", workers=1, progress=False)
    root = base / "ds"
    assert convert(bags, str(root), image_sizes=SIZES, workers=1, progress=False).ok
    return {"dataset": root, **{f"bag_{i}": Path(b) for i, b in enumerate(sorted(bags))}}


@pytest.fixture(scope="module")
def fresh(world, tmp_path_factory) -> Any:
    """A clean export of each format, made once: what every resumed export must equal."""
    made: dict[str, Path] = {}

    def get(fmt: str) -> Path:
        if fmt not in made:
            needs(fmt)
            made[fmt] = tmp_path_factory.mktemp(f"fresh_{fmt}") / "out"
            export(fmt, world["dataset"], made[fmt])
        return made[fmt]

    return get


# --------------------------------------------------------------------------- resume per episode


@pytest.mark.parametrize("fmt", FORMATS)
def test_a_second_run_skips_every_unchanged_episode(fmt, world, fresh, tmp_path):
    needs(fmt)
    out = tmp_path / "out"
    first = export(fmt, world["dataset"], out)
    assert statuses(first) == [(e, "done", "") for e in EPISODES]
    before = stamps(fmt, out)
    assert sorted(before) == list(EPISODES) and all(before.values())
    second = export(fmt, world["dataset"], out)
    assert statuses(second) == [(e, "skipped", UNCHANGED) for e in EPISODES]
    assert stamps(fmt, out) == before  # not one file of an episode written again
    assert "(0 written, 3 unchanged)" in second.lines()[0] and "(3 written, 0 unchanged)" in first.lines()[0]
    marker = json.loads((out / MARKER).read_text())
    assert marker["status"] == "complete" and sorted(marker["episodes"]) == list(EPISODES) and marker["failed"] == {}
    assert all(e["options_key"] == marker["options_key"] for e in marker["episodes"].values())
    same_export(out, fresh(fmt))
    assert not leftovers(out)


@pytest.mark.parametrize("fmt", FORMATS)
def test_a_changed_episode_is_the_only_one_written_again(fmt, world, tmp_path):
    """Converted again with another task label, episode_001 has another source: only its files are rewritten,
    and the export is the one a fresh export of the changed dataset gives."""
    from huron_data.convert import convert

    needs(fmt)
    root = tmp_path / "ds"
    shutil.copytree(world["dataset"], root)
    out = tmp_path / "out"
    export(fmt, root, out)
    before = stamps(fmt, out)
    assert convert([world["bag_1"]], str(root), image_sizes=SIZES, labels={"task": "turn around"}, progress=False).ok
    assert Dataset(root).episode_meta("episode_001").labels["task"] == "turn around"
    again = export(fmt, root, out)
    assert statuses(again) == [
        ("episode_000", "skipped", UNCHANGED),
        ("episode_001", "done", ""),
        ("episode_002", "skipped", UNCHANGED),
    ]
    after = stamps(fmt, out)
    assert after["episode_000"] == before["episode_000"] and after["episode_002"] == before["episode_002"]
    assert not set(after["episode_001"].values()) & set(before["episode_001"].values())
    export(fmt, root, tmp_path / "fresh")
    same_export(out, tmp_path / "fresh")
    if fmt == "lerobot":  # the changed episode's task is the export's second task; the others keep theirs
        tasks = pq.read_table(out / "meta" / "tasks.parquet").to_pylist()
        assert [t["__index_level_0__"] for t in tasks] == ["navigate", "turn around"]


@pytest.mark.parametrize("fmt", ["lerobot", "foxglove"])
def test_added_and_dropped_episodes_write_and_remove_only_those(fmt, world, tmp_path):
    """LeRobot re-indexes and re-chunks from the kept pieces; Foxglove writes one more file, removes one."""
    needs(fmt)
    out = tmp_path / "out"
    export(fmt, world["dataset"], out, episodes=("episode_000", "episode_002"))
    before = stamps(fmt, out)
    grown = export(fmt, world["dataset"], out)
    assert statuses(grown) == [
        ("episode_000", "skipped", UNCHANGED),
        ("episode_001", "done", ""),
        ("episode_002", "skipped", UNCHANGED),
    ]
    after = stamps(fmt, out)
    assert {e: after[e] for e in ("episode_000", "episode_002")} == before
    export(fmt, world["dataset"], tmp_path / "all")
    same_export(out, tmp_path / "all")
    shrunk = export(fmt, world["dataset"], out, episodes=("episode_002",))
    assert statuses(shrunk) == [("episode_002", "skipped", UNCHANGED)]
    assert stamps(fmt, out) == {"episode_002": after["episode_002"]}  # the others' files are gone
    export(fmt, world["dataset"], tmp_path / "one", episodes=("episode_002",))
    same_export(out, tmp_path / "one")


def test_gnm_split_seed_and_name_rewrite_no_segment(world, fresh, tmp_path):
    """What only the finish depends on (the split, its seed, the configs' name) keeps every segment folder."""
    out = tmp_path / "out"
    export("gnm", world["dataset"], out)
    before = stamps("gnm", out)
    again = export("gnm", world["dataset"], out, split=0.5, seed=3, name="huron")
    assert [r.status for r in again.results] == ["skipped"] * 3 and stamps("gnm", out) == before
    export("gnm", world["dataset"], tmp_path / "fresh", split=0.5, seed=3, name="huron")
    same_export(out, tmp_path / "fresh", skip=("splits/sacson/",))  # the earlier name's split folder stays
    names = (out / "splits" / "huron" / "train" / "traj_names.txt").read_text().split()
    names += (out / "splits" / "huron" / "test" / "traj_names.txt").read_text().split()
    assert sorted(names) == sorted(s.name for s in again.segments)


@pytest.mark.parametrize("fmt", FORMATS)
def test_an_episode_whose_files_are_gone_is_written_again(fmt, world, fresh, tmp_path):
    needs(fmt)
    out = tmp_path / "out"
    export(fmt, world["dataset"], out)
    before = stamps(fmt, out)
    for path in episode_paths(fmt, out, "episode_001"):
        path.unlink()
    again = export(fmt, world["dataset"], out)
    assert [(r.episode_id, r.status) for r in again.results] == [
        ("episode_000", "skipped"),
        ("episode_001", "done"),
        ("episode_002", "skipped"),
    ]
    assert {e: v for e, v in stamps(fmt, out).items() if e != "episode_001"} == {
        e: v for e, v in before.items() if e != "episode_001"
    }
    same_export(out, fresh(fmt))


# --------------------------------------------------------------------------- one failure rule


def damage_images(root: Path, episode: str) -> dict[Path, bytes]:
    """Cut every image file of ``episode`` in half; returns what they held."""
    kept = {}
    for path in sorted((root / "episodes" / episode / "images").glob("*.mcap")):
        kept[path] = path.read_bytes()
        with open(path, "r+b") as f:
            f.truncate(len(kept[path]) // 2)
    return kept


@pytest.mark.parametrize("fmt", FORMATS)
def test_a_failed_episode_is_recorded_the_others_exported_and_the_rerun_writes_only_it(fmt, world, fresh, tmp_path):
    needs(fmt)
    root = tmp_path / "ds"
    shutil.copytree(world["dataset"], root)
    kept = damage_images(root, "episode_001")
    out = tmp_path / "out"
    report = export(fmt, root, out)
    assert [(r.episode_id, r.status) for r in report.results] == [
        ("episode_000", "done"),
        ("episode_001", "failed"),
        ("episode_002", "done"),
    ]
    reason = report.failed[0].reason
    assert ".mcap" in reason and "episode_001" in reason, reason
    with pytest.raises(ProcessingError, match=r"export_\w+: 1 episode\(s\) failed, e\.g\. episode_001: "):
        report.raise_for_failures()
    marker = json.loads((out / MARKER).read_text())
    assert marker["status"] == "incomplete" and sorted(marker["episodes"]) == ["episode_000", "episode_002"]
    assert list(marker["failed"]) == ["episode_001"] and marker["failed"]["episode_001"] == reason
    assert not list(out.glob("episode_001*")) and not (out / CACHE_DIR / "episode_001").exists()
    assert not leftovers(out)
    if fmt == "gnm":  # the others are a whole export: their segments in the splits
        listed = (out / "splits" / "sacson" / "train" / "traj_names.txt").read_text().split()
        listed += (out / "splits" / "sacson" / "test" / "traj_names.txt").read_text().split()
        assert sorted(listed) == sorted(s.name for s in report.segments) and listed
        assert {s.episode_id for s in report.segments} == {"episode_000", "episode_002"}
    if fmt == "lerobot":
        info = json.loads((out / "meta" / "info.json").read_text())
        assert info["total_episodes"] == 2 and report.summary["episodes"] == 2
    if fmt == "foxglove":
        assert sorted(p.name for p in out.glob("*.mcap")) == ["episode_000.mcap", "episode_002.mcap"]

    for path, data in kept.items():  # repaired: the rerun writes the failed episode only
        path.write_bytes(data)
    again = export(fmt, root, out)
    assert statuses(again) == [
        ("episode_000", "skipped", UNCHANGED),
        ("episode_001", "done", ""),
        ("episode_002", "skipped", UNCHANGED),
    ]
    assert json.loads((out / MARKER).read_text())["status"] == "complete"
    same_export(out, fresh(fmt), roots=(root, world["dataset"]))


def test_the_command_line_prints_the_failure_and_exits_non_zero_naming_it(world, tmp_path, capsys):
    from cli.main import main

    root = tmp_path / "ds"
    shutil.copytree(world["dataset"], root)
    damage_images(root, "episode_001")
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as info:
        main(["export", str(root), "--format", "gnm", "-o", str(out), "--min-length", "5", "-q"])
    assert info.value.code == 1
    got = capsys.readouterr()
    assert got.out.startswith(f"{out}: ") and "segments from 2 episodes (2 written, 0 unchanged)" in got.out
    err = got.err.strip().splitlines()
    assert [ln for ln in err if ln.startswith("failed ")] == [next(ln for ln in err if "failed   episode_001: " in ln)]
    assert "Traceback" not in got.err
    assert err[-1].startswith("huron-data: error: export_gnm: 1 episode(s) failed, e.g. episode_001: "), err


# --------------------------------------------------------------------------- the one output check


@pytest.mark.parametrize("fmt", FORMATS)
def test_the_output_check_refuses_a_file_another_format_a_foreign_directory_and_the_dataset(
    fmt, world, fresh, tmp_path
):
    needs(fmt)
    root = world["dataset"]
    in_the_way = tmp_path / "a_file"
    in_the_way.write_text("x")
    with pytest.raises(UsageError, match=rf"^output {in_the_way} exists and is not a directory; choose a new or"):
        export(fmt, root, in_the_way)
    other = "foxglove" if fmt == "gnm" else "gnm"
    needs(other)
    theirs = tmp_path / "theirs"
    shutil.copytree(fresh(other), theirs)
    held = sorted(p.relative_to(theirs) for p in theirs.rglob("*"))
    with pytest.raises(UsageError, match=rf"^output {theirs} holds a '{other}' export, not {fmt}; choose another"):
        export(fmt, root, theirs)
    assert sorted(p.relative_to(theirs) for p in theirs.rglob("*")) == held  # untouched
    with pytest.raises(UsageError, match=rf"^output {root / 'x'} lies inside the dataset {root}; choose a directory"):
        export(fmt, root, root / "x")
    assert not (root / "x").exists()
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(UsageError, match=r"is not empty and not a huron-data export \(no huron_export.json; holds "):
        export(fmt, root, foreign)
    assert sorted(p.name for p in foreign.iterdir()) == ["notes.txt"]


def test_the_output_check_on_markers_and_what_a_killed_export_left(world, fresh, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(fresh("gnm"), out)
    marker = check_export_output(out, "gnm", world["dataset"])
    assert marker is not None and marker.export_format == "gnm" and marker.status == "complete"
    assert sorted(marker.episodes) == list(EPISODES) and marker.options_key
    assert check_export_output(tmp_path / "new", "gnm") is None
    doc = json.loads((out / MARKER).read_text())
    (out / MARKER).write_text(json.dumps({**doc, "format_version": 99}))
    with pytest.raises(DatasetError, match="is huron-export v99, newer than huron-data"):
        check_export_output(out, "gnm")
    (out / MARKER).write_text("{")
    with pytest.raises(UsageError, match=rf"^output {out}: huron_export.json is unreadable \(.*\); remove {out} or"):
        check_export_output(out, "gnm")
    # the locks, staging and temporary files a killed export leaves are its own: the directory counts as empty
    killed = tmp_path / "killed"
    (killed / ".staging" / "episode_000_0.123.456").mkdir(parents=True)
    (killed / ".writer.lock").write_text("")
    (killed / ".huron_export.json.abc123.tmp").write_text("{")
    assert check_export_output(killed, "gnm") is None
    report = export("gnm", world["dataset"], killed)
    assert report.ok and not leftovers(killed) and not (killed / ".huron_export.json.abc123.tmp").exists()


def test_the_command_line_refuses_another_formats_export_in_one_line(world, fresh, capsys):
    from cli.main import main

    theirs = fresh("gnm")
    with pytest.raises(SystemExit) as info:
        main(["export", str(world["dataset"]), "--format", "lerobot", "-o", str(theirs), "-q"])
    err = capsys.readouterr().err
    assert info.value.code == 2 and err.count("\n") == 1, err
    assert err == f"huron-data: error: output {theirs} holds a 'gnm' export, not lerobot; choose another directory\n"


# --------------------------------------------------------------------------- the marker


def as_before(doc: dict[str, Any]) -> dict[str, Any]:
    """A marker as huron-data wrote it before the export stage was shared (issue 22): no options key, no failed
    episodes; GNM and LeRobot without per-episode entries (Foxglove's entries had both keys already); LeRobot's
    without a command."""
    old = {k: v for k, v in doc.items() if k not in ("options_key", "failed")}
    if doc["export_format"] != "foxglove":
        del old["episodes"]
    if doc["export_format"] == "lerobot":
        old.pop("command", None)
    return old


@pytest.mark.parametrize("fmt", FORMATS)
def test_an_export_from_before_is_replaced_or_resumed(fmt, world, fresh, tmp_path):
    """GNM and LeRobot markers written before list no episode: every episode is written again (replaced);
    Foxglove's listed each episode with its keys: they are resumed (unchanged)."""
    needs(fmt)
    out = tmp_path / "out"
    shutil.copytree(fresh(fmt), out)
    if fmt == "lerobot":
        shutil.rmtree(out / CACHE_DIR)  # it kept no pieces: its staged episodes were removed when it completed
    doc = json.loads((out / MARKER).read_text())
    (out / MARKER).write_text(json.dumps(as_before(doc)))
    old = ExportMarker.from_json(json.loads((out / MARKER).read_text()), out / MARKER)
    assert old.export_format == fmt and old.options_key == "" and old.failed == {}
    report = export(fmt, world["dataset"], out)
    want = UNCHANGED if fmt == "foxglove" else ""
    assert [(r.episode_id, r.reason) for r in report.results] == [(e, want) for e in EPISODES]
    same_export(out, fresh(fmt))


def test_the_marker_round_trip_and_its_entries(fresh):
    out = fresh("gnm")
    doc = json.loads((out / MARKER).read_text())
    marker = ExportMarker.from_json(doc, out / MARKER)
    assert marker.to_json() == doc and ExportMarker.from_json(marker.to_json(), "x") == marker
    assert set(marker.extra) == {"segments", "splits", "counts", "images", "skipped_episodes"}
    for entry in marker.episodes.values():
        assert entry.value["counts"]["segments"] == len(entry.value["segments"])
        assert entry.value["frames"] == sum(len(list((out / s).glob("*.jpg"))) for s in entry.value["segments"])
        assert entry.value["frames"] == entry.value["counts"]["samples"]
    assert sum(len(e.value["segments"]) for e in marker.episodes.values()) == len(doc["segments"]) > 0
    entry = marker.episodes["episode_000"]
    again = EpisodeEntry.from_json({**entry.to_json(), "warnings": ["w"]})
    assert again.warnings == ("w",) and again.value == entry.value and again.to_json()["warnings"] == ["w"]
    with pytest.raises(DatasetError, match="is not a huron-export document"):
        ExportMarker.from_json({"format": "huron-dataset"}, "somewhere")


# --------------------------------------------------------------------------- the workers' guard, the registry


def write_a_file(out: str, name: str) -> dict[str, Any]:
    """A piece writer for the guard's test: one file into ``out``."""
    (Path(out) / name).write_text("written")
    return {"file": name}


def test_a_piece_whose_export_is_gone_is_refused_before_it_writes(tmp_path):
    from huron_data.format.manifest import writer_lock

    out = tmp_path / "out"
    with writer_lock(out, "export_test", heal=False) as writer:
        assert run_piece(writer.token, write_a_file, str(out), "mine.txt") == {"file": "mine.txt"}
        with pytest.raises(DatasetBusyError, match="the writer this work belongs to is gone"):
            run_piece("another run's token", write_a_file, str(out), "stale.txt")
    with pytest.raises(DatasetBusyError, match="no longer held"):
        run_piece(writer.token, write_a_file, str(out), "late.txt")
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == ["mine.txt"]


def test_each_format_is_a_target_in_the_registry():
    for fmt in FORMATS:
        target = get_target(fmt)
        assert target.name == fmt and target.stage == f"export_{fmt}"
    with pytest.raises(UsageError, match=r"unknown export format 'rlds'; formats: foxglove, gnm, lerobot"):
        get_target("rlds")
