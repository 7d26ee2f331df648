"""validate finds every corruption, one line each, without a traceback (issue 11, item 4).

A small dataset (two converted bags, with the pedestrians, chain and graph outputs) is
damaged byte by byte in a copy per test; every file of an episode and of derived/,
episode.json included, is in a checksum inventory that validate checks.
"""

from __future__ import annotations

import json
import re
import struct
import subprocess
import sys
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from huron_data.convert import convert
from huron_data.format.outputs import OutputInventory
from huron_data.format.reader import Dataset
from huron_data.format.validate import validate_dataset
from huron_data.processors.chain import ChainOptions, run_chain
from huron_data.processors.graph import GraphOptions, run_graph
from huron_data.processors.pedestrians import PedestriansOptions, run_pedestrians
from tests.bagfactory import BagSpec, write_ros1_bag

EPISODE = "run0"


def build_dataset(base: Path) -> Path:
    """Two 3 s episodes (training copies of spherical), then every processor that writes tables."""
    base.mkdir(parents=True, exist_ok=True)
    bags = [write_ros1_bag(base / f"run{i}.bag", BagSpec(duration_s=3)) for i in range(2)]
    root = base / "ds"
    assert convert(bags, root, image_sizes={"spherical": (64, 32)}, progress=False).ok
    assert run_pedestrians(root, PedestriansOptions(detector="lidar"), progress=False).ok
    assert run_chain(root, ChainOptions(), progress=False).ok
    assert run_graph(root, GraphOptions(), progress=False).ok
    return root


# the fixtures sound_dataset and ds_root (a fresh copy of build_dataset's dataset) are in tests/format/conftest.py


def edir(root: Path) -> Path:
    return root / "episodes" / EPISODE


def flip(path: Path, at: int) -> None:
    data = bytearray(path.read_bytes())
    data[at] ^= 0xFF
    path.write_bytes(bytes(data))


def truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def remove(*paths: Path) -> None:
    for path in paths:
        path.unlink()


def edit_episode_json(root: Path, change) -> None:
    path = edir(root) / "episode.json"
    doc = json.loads(path.read_text())
    change(doc)
    path.write_text(json.dumps(doc, indent=2))


def run_validate(root: Path, *args: str) -> subprocess.CompletedProcess:
    """The CLI as a user runs it (the installed package, from the dataset's parent directory)."""
    return subprocess.run(
        [sys.executable, "-m", "cli.main", "validate", str(root), *args],
        cwd=root.parent,
        capture_output=True,
        text=True,
    )


# ----------------------------------------------------------------- sound


def test_a_sound_dataset_with_every_output_validates(ds_root):
    assert validate_dataset(ds_root) == []
    inventory = OutputInventory.load(edir(ds_root))
    assert set(inventory.files) == {
        "pedestrians.parquet",
        "detections.parquet",
        "graph_nodes.parquet",
        "graph_edges.parquet",
        "graph_tags.parquet",
    }
    assert not inventory.pending
    assert set(OutputInventory.load(ds_root / "derived").files) == {
        "chain_anchors.parquet",
        "chain_matches.parquet",
        "chain_pairs.parquet",
    }
    done = run_validate(ds_root)
    assert done.returncode == 0 and done.stdout.strip().endswith(": ok"), done.stderr


# ----------------------------------------------------------------- each corruption, one line naming the file

MCAP = "images/spherical.mcap"


def _footer(path: Path) -> int:
    """An offset inside a Parquet file's footer (thrift metadata), before its length and magic."""
    data = path.read_bytes()
    (footer_len,) = struct.unpack("<I", data[-8:-4])
    return len(data) - 8 - footer_len // 2


CASES = {
    # name: (damage, expected line with checksums, expected line without)
    "mcap magic": (
        lambda r: flip(edir(r) / MCAP, 1),
        r"episode run0: file images/spherical\.mcap fails its xxh3_128 checksum \(corrupted or modified\); "
        r"delete .*episodes/run0 and re-run `huron-data convert` on its sources",
        r"episode run0: spherical\.mcap: MCAP indexes unreadable \(.*spherical\.mcap is not a readable MCAP file "
        r"\(InvalidMagic",
    ),
    "mcap truncated": (
        lambda r: truncate(edir(r) / MCAP),
        r"episode run0: file images/spherical\.mcap has \d+ bytes, expected \d+ \(truncated or modified\); delete",
        None,
    ),
    "parquet truncated": (
        lambda r: truncate(edir(r) / "odometry.parquet"),
        r"episode run0: file odometry\.parquet has \d+ bytes, expected \d+ \(truncated or modified\)",
        None,
    ),
    "parquet footer": (
        lambda r: flip(edir(r) / "scan.parquet", _footer(edir(r) / "scan.parquet")),
        r"episode run0: file scan\.parquet fails its xxh3_128 checksum",
        r"episode run0: scan\.parquet cannot be read as table scan \(.*\); delete .*run0 and re-run",
    ),
    "chain_pairs truncated": (
        lambda r: truncate(r / "derived" / "chain_pairs.parquet"),
        r"derived: file chain_pairs\.parquet has \d+ bytes, expected \d+ \(truncated or modified\); "
        r"re-run `huron-data chain --force`",
        None,
    ),
    "pedestrians deleted": (
        lambda r: (edir(r) / "pedestrians.parquet").unlink(),
        r"episode run0: pedestrians\.parquet is missing \(outputs\.json lists it\); "
        r"re-run `huron-data pedestrians --force`",
        None,
    ),
    "pedestrians damaged": (
        lambda r: flip(edir(r) / "pedestrians.parquet", _footer(edir(r) / "pedestrians.parquet")),
        r"episode run0: file pedestrians\.parquet fails its xxh3_128 checksum \(corrupted or modified\); "
        r"re-run `huron-data pedestrians --force`",
        r"episode run0: pedestrians\.parquet cannot be read as table pedestrians",
    ),
    "pedestrians and inventory deleted": (
        lambda r: remove(edir(r) / "pedestrians.parquet", edir(r) / "outputs.json"),
        r"episode run0: outputs\.json is missing, so the processor tables cannot be checked \(found: "
        r"detections\.parquet, graph_edges.*\); re-run `huron-data graph --force` and `huron-data pedestrians --force`",
        None,
    ),
    "inventory damaged": (
        lambda r: (edir(r) / "outputs.json").write_text("{not json"),
        r"episode run0: outputs\.json is damaged \(Expecting property name.*\), so the processor tables cannot be "
        r"checked \(found: detections\.parquet, .*\); re-run `huron-data graph --force` and `huron-data pedestrians",
        None,
    ),
    "camera fx edited": (
        lambda r: edit_episode_json(r, lambda d: d["cameras"]["fisheye"].update(fx=d["cameras"]["fisheye"]["fx"] + 1)),
        r"episode run0: episode\.json differs from its entry in manifest\.json at cameras\.fisheye\.fx "
        r"\(edited or damaged\); restore it, or delete .*run0 and re-run `huron-data convert`",
        None,
    ),
    "extrinsics edited": (
        lambda r: edit_episode_json(r, lambda d: d["extrinsics"]["edges"][0]["xyz"].__setitem__(0, 9.0)),
        r"episode run0: episode\.json differs from its entry in manifest\.json at extrinsics\.edges\[0\]\.xyz\[0\]",
        None,
    ),
    "start_ns edited": (
        lambda r: edit_episode_json(r, lambda d: d.update(start_ns=d["start_ns"] - 1)),
        r"episode run0: episode\.json differs from its entry in manifest\.json at duration_s, start_ns ",
        None,
    ),
    "episodes.parquet truncated": (
        lambda r: truncate(r / "episodes.parquet"),
        r"episodes\.parquet cannot be read \(.*\); re-run `huron-data convert` on the dataset's inputs to rewrite it",
        None,
    ),
    "stray file": (
        lambda r: (edir(r) / "notes.txt").write_text("mine"),
        r"episode run0: notes\.txt is in no inventory \(added by hand\?\); "
        r"re-run the processor that writes it with --force to record it, or remove it",
        None,
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_each_corruption_is_one_line_naming_the_file_and_what_to_do(ds_root, case):
    damage, with_checksums, without = CASES[case]
    damage(ds_root)
    problems = validate_dataset(ds_root)
    assert len(problems) == 1, problems
    assert "\n" not in problems[0]
    assert re.fullmatch(with_checksums + ".*", problems[0]), problems[0]
    fast = validate_dataset(ds_root, checksums=False)
    if without is None:
        assert fast == problems
    else:
        assert len(fast) == 1 and re.fullmatch(without + ".*", fast[0]), fast


def test_episodes_table_that_disagrees_with_the_manifest(ds_root):
    path = ds_root / "episodes.parquet"
    t = pq.read_table(path)
    starts = t["start_ns"].to_pylist()
    starts[0] += 1
    pq.write_table(t.set_column(t.schema.get_field_index("start_ns"), "start_ns", pa.array(starts, pa.int64())), path)
    (problem,) = validate_dataset(ds_root)
    assert problem.startswith(f"episodes.parquet: the row of episode {EPISODE} differs from the manifest in start_ns;")


def test_the_cli_prints_one_line_per_problem_and_no_traceback(ds_root):
    flip(edir(ds_root) / MCAP, 1)
    truncate(ds_root / "derived" / "chain_pairs.parquet")
    (edir(ds_root) / "pedestrians.parquet").unlink()
    edit_episode_json(ds_root, lambda d: d.update(start_ns=d["start_ns"] + 5))
    truncate(ds_root / "episodes.parquet")
    for args in ((), ("--no-checksums",)):
        done = run_validate(ds_root, *args)
        assert done.returncode == 1
        assert "Traceback" not in done.stderr
        lines = done.stderr.strip().splitlines()
        assert lines[-1] == f"{ds_root}: 5 problem(s)", done.stderr
        assert all(line.startswith("problem: ") for line in lines[:-1])
        for needle in ("spherical.mcap", "chain_pairs.parquet", "pedestrians.parquet", "start_ns", "episodes.parquet"):
            assert sum(needle in line for line in lines) == 1, (needle, done.stderr)


# ----------------------------------------------------------------- processor tables: old or new at every step


@pytest.mark.parametrize("step", [1, 2, 3])
def test_a_table_write_killed_at_any_step_leaves_old_or_new(ds_root, step, monkeypatch):
    """write_table records the new entry as pending, renames the file, then commits the entry: stopped after
    any of the three, the dataset validates and reads as the old table or the new one."""
    import huron_data.format.outputs as outputs

    ds = Dataset(ds_root)
    old = ds.table("graph_nodes", EPISODE)
    new = old.slice(0, 1)
    steps = {"n": 0}

    class Killed(BaseException):
        pass

    def after(fn):
        def wrapped(*args, **kwargs):
            fn(*args, **kwargs)
            steps["n"] += 1
            if steps["n"] == step:
                raise Killed

        return wrapped

    monkeypatch.setattr(outputs, "_replace_file", after(outputs._replace_file))
    monkeypatch.setattr(OutputInventory, "write", after(OutputInventory.write))
    with pytest.raises(Killed):
        ds.write_table("graph_nodes", new, EPISODE)
    monkeypatch.undo()
    assert validate_dataset(ds_root) == []
    got = Dataset(ds_root).table("graph_nodes", EPISODE)
    assert got.equals(new if step >= 2 else old)
    ds.write_table("graph_nodes", new, EPISODE)  # the next write completes
    assert not OutputInventory.load(edir(ds_root)).pending
    assert validate_dataset(ds_root) == []


def test_validate_while_convert_commits_sees_one_consistent_view(tmp_path):
    """validate run again and again while `convert` commits episode after episode (another process): every
    answer is "sound" or names the writer; never a false mismatch between the manifest and episodes.parquet."""
    import subprocess
    import sys
    import time

    from huron_data.format.validate import validate_dataset
    from tests.bagfactory import BagSpec, write_ros1_bag

    bags = [write_ros1_bag(tmp_path / f"r{i:02d}.bag", BagSpec(duration_s=1.0)) for i in range(12)]
    root = tmp_path / "ds"
    # a first episode, so that the dataset exists when the loop starts
    subprocess.run(
        [sys.executable, "-c", "from cli.main import main; main()", "convert", str(bags[0]), "-o", str(root), "-q"],
        check=True,
        capture_output=True,
    )
    writer = subprocess.Popen(
        [sys.executable, "-c", "from cli.main import main; main()", "convert", *map(str, bags), "-o", str(root), "-q"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    answers = []
    deadline = time.monotonic() + 120
    while writer.poll() is None and time.monotonic() < deadline:
        answers.append(validate_dataset(root, checksums=False))
    assert writer.wait(timeout=60) == 0, writer.stderr.read().decode() if writer.stderr else ""
    assert len(answers) >= 3
    false = [a for a in answers if a and "is being written by convert" not in a[0]]
    assert false == [], false[0]
    assert validate_dataset(root) == []
