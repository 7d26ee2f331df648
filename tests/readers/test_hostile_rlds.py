"""Hostile RLDS (TFDS) copies (issue 20, item 8): the metadata is not trusted.

Each test copies the committed fixture (written by TFDS's own builder, tests/peers/write_rlds.py) into
tmp_path and damages the copy: shardLengths that disagree with the shards, are not numbers or are absurd,
filepathTemplate / name / symlinks that lead out of the directory, records whose CRCs are right but whose
protobuf is not. Every path the metadata names must resolve inside the dataset directory, every count is
checked against the records actually there, and a bad dataset fails as one input (its episode
``<name>_metadata``) with one line naming the file and the field; the other inputs still convert.
"""

from __future__ import annotations

import json
import multiprocessing
import random
import re
import shutil
import struct
import tracemalloc
from collections import Counter
from pathlib import Path
from typing import Any

import pytest

from cli.main import main
from huron_data.convert import ConvertOptions, run_convert
from huron_data.errors import HuronError
from huron_data.format.reader import Dataset
from huron_data.readers.tfrecord import iter_records, locate, masked_crc32c, parse_example
from tests.conftest import DATA

RLDS = DATA / "rlds" / "berkeley_gnm_sac_son" / "0.1.0"
SHARDS = sorted(p.name for p in RLDS.glob("*.tfrecord-*"))
NAME = "berkeley_gnm_sac_son"


def source_steps() -> list[int]:
    """The steps of each episode of the fixture in file order (the order the reader numbers them)."""
    steps = []
    for shard in SHARDS:
        for _, data in iter_records(RLDS / shard):
            steps.append(len(parse_example(data)["steps/is_first"]))
    return steps


def copy_rlds(tmp_path: Path, label: str = "in") -> Path:
    root = tmp_path / label / NAME / "0.1.0"
    shutil.copytree(RLDS, root)
    return root


def edit_info(root: Path, split: dict[str, Any] | None = None, **top: Any) -> None:
    path = root / "dataset_info.json"
    info = json.loads(path.read_text())
    info.update(top)
    if split is not None:
        info["splits"][0].update(split)
    path.write_text(json.dumps(info))


def convert(inputs: list[Path], out: Path, **options: Any) -> Any:
    opts = ConvertOptions(inputs=tuple(str(p) for p in inputs), profile="oxe_sac_son", keep_going=True, **options)
    return run_convert(out, opts, progress=False)


def outcome(report: Any) -> dict[str, tuple[str, str | None]]:
    return {r.episode_id: (r.status, r.reason) for r in report.results}


def one_failure(report: Any) -> str:
    """The one result of a dataset that fails as one input: its episode ``<name>_metadata``, failed, one line."""
    assert [(r.episode_id, r.status) for r in report.results] == [(f"{NAME}_metadata", "failed")], outcome(report)
    reason = report.results[0].reason
    assert "\n" not in reason and "Traceback" not in reason
    return reason


def run_cli(args: list[Any], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    out = capsys.readouterr()
    return int(exc.value.code or 0), out.out, out.err


# ----------------------------------------------------------------- shardLengths against the records there


def test_shard_lengths_that_undercount_read_every_record_and_say_so(tmp_path, capsys):
    root = copy_rlds(tmp_path)
    edit_info(root, {"shardLengths": ["1", "1"]})  # the shards hold 2 and 1
    report = convert([root], tmp_path / "ds")
    assert [r.status for r in report.results] == ["done"] * 3
    ds = Dataset(tmp_path / "ds")
    assert [ds.episode_meta(e).counts.frames["fisheye"] for e in ds.episode_ids] == source_steps()
    for eid in ds.episode_ids:
        (note,) = [w for w in ds.episode_meta(eid).warnings if "shardLengths" in w]
        assert f"dataset_info.json: split 'train' shardLengths[0] says 1 records but {SHARDS[0]} holds 2" in note
    code, _, err = run_cli(["convert", root, "-o", tmp_path / "cli", "-q"], capsys)
    assert code == 0 and err.count("warning:") >= 3 and "shardLengths[0] says 1 records" in err


def test_shard_lengths_that_overcount_fail_the_dataset_naming_the_field(tmp_path):
    root = copy_rlds(tmp_path)
    edit_info(root, {"shardLengths": ["3", "1"]})
    reason = one_failure(convert([root], tmp_path / "ds"))
    assert f"shardLengths[0] says 3 records but {SHARDS[0]} holds 2 (its records end cleanly at byte 90348)" in reason
    assert "download the shard again" in reason and "correct shardLengths" in reason


@pytest.mark.parametrize(
    "lengths, message",
    [
        (["-1", "1"], r"shardLengths\[0\] is '-1', not a number of records"),
        (["abc", "1"], r"shardLengths\[0\] is 'abc', not a number of records"),
        ([2.5, "1"], r"shardLengths\[0\] is 2\.5, not a number of records"),
        ([True, "1"], r"shardLengths\[0\] is True, not a number of records"),
        ("21", r"split 'train' shardLengths is '21', not a list"),
        (["-1"], r"shardLengths\[0\] is '-1', not a number of records"),
    ],
)
def test_shard_lengths_that_are_not_counts_are_one_line(tmp_path, lengths, message):
    root = copy_rlds(tmp_path)
    edit_info(root, {"shardLengths": lengths})
    reason = one_failure(convert([root], tmp_path / "ds"))
    assert re.search(message, reason), reason
    assert str(root / "dataset_info.json") in reason and "restore it from the dataset's source" in reason


MEMORY_LIMIT = 6 << 30  # address space of a worker: the unbounded allocations these inputs once made stop there
TIMEOUT_S = 120


def _limit_memory(limit: int) -> None:
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


def isolated(fn: Any, cases: list[Any], timeout: float = TIMEOUT_S, workers: int = 2) -> list[Any]:
    """``fn(case)`` for each case in worker processes with bounded memory; a case that does not finish in
    ``timeout`` seconds fails the test (a hang, or memory growing without bound, is a finding, not a stuck run)."""
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(workers, initializer=_limit_memory, initargs=(MEMORY_LIMIT,)) as pool:
        jobs = [pool.apply_async(fn, (case,)) for case in cases]
        out = []
        for case, job in zip(cases, jobs):
            try:
                out.append(job.get(timeout=timeout))
            except multiprocessing.TimeoutError:
                pool.terminate()
                pytest.fail(f"{case} did not finish in {timeout} s")
        return out


def _convert_measured(args: tuple[str, str]) -> dict[str, Any]:
    """Convert in a worker, with the peak of Python's allocations."""
    tracemalloc.start()
    try:
        got = _convert_case(args)
        got["peak"] = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return got


def test_absurd_shard_lengths_fail_at_once_with_flat_memory(tmp_path):
    """["1000000000"] made the reader list a billion episodes (1.27 GB after 60 s): now the records are counted."""
    single = tmp_path / "single" / NAME / "0.1.0"
    single.mkdir(parents=True)
    for meta in ("dataset_info.json", "features.json"):
        shutil.copy(RLDS / meta, single / meta)
    shutil.copy(RLDS / SHARDS[0], single / f"{NAME}-train.tfrecord-00000-of-00001")
    edit_info(single, {"shardLengths": ["1000000000"]})
    two = copy_rlds(tmp_path)
    edit_info(two, {"shardLengths": ["1000000000", "1"]})
    cut = copy_rlds(tmp_path, "cut")  # a damaged shard: only the metadata counts its records, within the bytes
    (cut / SHARDS[0]).write_bytes((RLDS / SHARDS[0]).read_bytes()[:-100])
    edit_info(cut, {"shardLengths": ["1000000000", "1"]})
    runs = isolated(_convert_measured, [(str(d), str(tmp_path / f"ds{k}")) for k, d in enumerate([single, two, cut])])
    for got in runs:
        assert "raised" not in got, got["raised"]
        assert got["peak"] < 64 << 20, got["peak"]
        assert [r[:2] for r in got["results"]] == [(f"{NAME}_metadata", "failed")]
    first, second, third = (got["results"][0][2] for got in runs)
    assert f"shardLengths[0] says 1000000000 records but {NAME}-train.tfrecord-00000-of-00001 holds 2" in first
    assert f"shardLengths[0] says 1000000000 records but {SHARDS[0]} holds 2" in second
    assert f"shardLengths[0] says 1000000000 records but {SHARDS[0]} (90248 bytes, damaged at byte" in third
    assert "cannot hold more than" in third


def test_a_damaged_shard_still_lists_the_records_the_metadata_counts(tmp_path):
    """A cut-off shard: its intact records convert, the lost ones fail by name, later shards keep their numbers."""
    root = copy_rlds(tmp_path)
    data = (root / SHARDS[0]).read_bytes()
    (root / SHARDS[0]).write_bytes(data[: locate(RLDS / SHARDS[0], 1).offset + 10])
    status = outcome(convert([root], tmp_path / "ds"))
    assert status[f"{NAME}_train_000000"][0] == "done"
    assert status[f"{NAME}_train_000001"][0] == "failed" and "cut off" in str(status[f"{NAME}_train_000001"][1])
    assert status[f"{NAME}_train_000002"][0] == "done"  # shard 1 is still episode 2
    # bytes after the records shardLengths counts: the records convert, and every episode says what was not read
    junk = copy_rlds(tmp_path, "junk")
    (junk / SHARDS[1]).write_bytes((RLDS / SHARDS[1]).read_bytes() + b"\x07" * 40)
    report = convert([junk], tmp_path / "ds_junk")
    assert [r.status for r in report.results] == ["done"] * 3
    for r in report.results:
        (note,) = [w for w in r.value["warnings"] if SHARDS[1] in w]
        assert f"{SHARDS[1]} is damaged after its 1 intact records (no record can be framed from byte 42036 on)" in note


# ----------------------------------------------------------------- paths that leave the directory


def plant(tmp_path: Path) -> Path:
    """A copy of the shards outside the dataset directory: what a hostile template would make the reader read."""
    outside = tmp_path / "outside"
    outside.mkdir()
    for shard in SHARDS:
        shutil.copy(RLDS / shard, outside / shard)
    return outside


@pytest.mark.parametrize("kind", ["absolute", "dotdot"])
def test_a_file_path_template_outside_the_directory_is_refused(tmp_path, kind):
    outside = plant(tmp_path)
    root = copy_rlds(tmp_path)
    for shard in SHARDS:
        (root / shard).unlink()
    prefix = f"{outside}/" if kind == "absolute" else "../../../outside/"
    edit_info(root, {"filepathTemplate": prefix + "{DATASET}-{SPLIT}.{FILEFORMAT}-{SHARD_X_OF_Y}"})
    reason = one_failure(convert([root], tmp_path / "ds"))
    assert "dataset_info.json: split 'train' filepathTemplate is" in reason
    assert f"outside the dataset directory {root.resolve()}" in reason
    assert not (tmp_path / "ds" / "episodes").exists() or not list((tmp_path / "ds" / "episodes").iterdir())


def test_a_dataset_name_with_a_path_is_refused(tmp_path):
    outside = plant(tmp_path)
    root = copy_rlds(tmp_path)
    rel = f"../../../outside/{NAME}"  # {DATASET}-{SPLIT}... would name the planted shards
    assert (root / f"{rel}-train.tfrecord-00000-of-00002").resolve() == (outside / SHARDS[0]).resolve()
    edit_info(root, name=rel)
    reason = one_failure(convert([root], tmp_path / "ds"))
    assert f"dataset_info.json: name is '{rel}', not a dataset name" in reason


def test_a_shard_symlinked_out_of_the_directory_is_refused(tmp_path):
    outside = plant(tmp_path)
    root = copy_rlds(tmp_path)
    (root / SHARDS[1]).unlink()
    (root / SHARDS[1]).symlink_to(outside / SHARDS[1])
    reason = one_failure(convert([root], tmp_path / "ds"))
    assert f"{root.resolve() / SHARDS[1]} (shard 1 of split 'train', by its filepathTemplate) resolves to" in reason
    assert "outside the dataset directory" in reason


def test_other_metadata_fields_are_type_checked(tmp_path):
    cases = [
        ({"splits": {"train": 3}}, "splits is {'train': 3}, not a list"),
        ({"splits": ["train"]}, "splits[0] is 'train', not a split"),
        ({"splits": [{"name": "a/b", "shardLengths": ["2", "1"]}]}, "splits[0].name is 'a/b', not a split name"),
        ({"version": 7}, "version is 7, not a version string"),
    ]
    for k, (top, message) in enumerate(cases):
        root = copy_rlds(tmp_path, f"case{k}")
        edit_info(root, **top)
        assert message in one_failure(convert([root], tmp_path / f"ds{k}"))
    root = copy_rlds(tmp_path, "template")
    edit_info(root, {"filepathTemplate": "{DATASET}-{SPLIT}.{FILEFORMAT}-{OTHER}"})
    assert "not a TFDS template (it uses {OTHER})" in one_failure(convert([root], tmp_path / "dst"))
    root = copy_rlds(tmp_path, "features")
    features = json.loads((root / "features.json").read_text())
    steps = features["featuresDict"]["features"]["steps"]["sequence"]["feature"]["featuresDict"]["features"]
    steps["observation"]["featuresDict"]["features"]["state"]["tensor"]["shape"]["dimensions"] = ["three"]
    (root / "features.json").write_text(json.dumps(features))
    assert "features.json: feature steps/observation/state shape is" in one_failure(convert([root], tmp_path / "dsf"))


def test_one_bad_dataset_does_not_spoil_the_other_inputs(tmp_path, capsys):
    good = copy_rlds(tmp_path, "good")
    bad = copy_rlds(tmp_path, "bad")
    edit_info(bad, {"shardLengths": ["abc", "1"]})
    report = convert([bad, good], tmp_path / "ds")
    status = sorted((r.status, r.episode_id) for r in report.results)
    assert [s for s, _ in status] == ["done"] * 3 + ["failed"], status
    assert len(Dataset(tmp_path / "ds").episode_ids) == 3
    code, _, err = run_cli(["convert", bad, good, "-o", tmp_path / "cli", "-q", "--keep-going"], capsys)
    assert code == 1 and "Traceback" not in err
    (line,) = [x for x in err.splitlines() if x.startswith("FAILED")]
    assert line.startswith(f"FAILED  {NAME}_metadata: {bad.resolve()}/dataset_info.json: split 'train' shardLengths")


# ----------------------------------------------------------------- records whose CRCs are right but not their content


def reframe(data: bytes, offset: int, payload: bytes) -> bytes:
    """``data`` with the record whose data starts at ``offset`` replaced by ``payload``, framed with good CRCs."""
    (length,) = struct.unpack_from("<Q", data, offset - 12)
    head = struct.pack("<Q", len(payload))
    framed = head + struct.pack("<I", masked_crc32c(head)) + payload + struct.pack("<I", masked_crc32c(payload))
    return data[: offset - 12] + framed + data[offset + length + 4 :]


def test_a_record_without_a_declared_feature_fails_instead_of_losing_its_images(tmp_path):
    root = copy_rlds(tmp_path)
    shard = root / SHARDS[1]
    data = shard.read_bytes()
    span = locate(shard, 0)
    record = data[span.offset : span.offset + span.length]
    key = b"steps/observation/image"
    assert record.count(key) == 1
    shard.write_bytes(reframe(data, span.offset, record.replace(key, b"steps/observation/imagf")))
    status = outcome(convert([root], tmp_path / "ds"))
    state, reason = status[f"{NAME}_train_000002"]
    assert state == "failed" and "lacks feature steps/observation/image, which" in str(reason), reason
    assert [s for s, _ in status.values()].count("done") == 2


# ----------------------------------------------------------------- the random-damage sweep

SWEEP = 40
SEED = 20


def _varint(buf: bytes, pos: int) -> tuple[int, int]:
    result = shift = 0
    while True:
        b = buf[pos]
        result |= (b & 0x7F) << shift
        pos += 1
        if b < 0x80:
            return result, pos
        shift += 7


def tags(buf: bytes, start: int = 0, end: int | None = None, depth: int = 0) -> list[tuple[int, int]]:
    """(offset, depth) of the field tags of a ``tf.train.Example``: depth 0 Example, 1 Features (its map
    entries), 2 a map entry (name, value), 3 Feature (which list), 4 a list's values."""
    end = len(buf) if end is None else end
    found, pos = [], start
    while pos < end:
        found.append((pos, depth))
        key, pos = _varint(buf, pos)
        wire = key & 7
        if wire == 2:
            n, pos = _varint(buf, pos)
            if depth < 4 and not (depth == 2 and key >> 3 == 1):  # a map entry's name is a string, not a message
                found += tags(buf, pos, pos + n, depth + 1)
            pos += n
        elif wire == 0:
            _, pos = _varint(buf, pos)
        else:
            pos += 4 if wire == 5 else 8
    return found


def _damage(rng: random.Random, root: Path) -> str:
    shard = root / rng.choice(SHARDS)
    data = bytearray(shard.read_bytes())
    mode = rng.choice(["flip", "truncate", "reframe", "retag", "retag", "rename", "length"])
    spans = [s for s, _ in iter_records(shard)]
    if mode == "flip":  # raw bytes: the CRCs see it
        for _ in range(rng.randint(1, 8)):
            data[rng.randrange(len(data))] ^= rng.randrange(1, 256)
    elif mode == "truncate":
        del data[rng.randrange(len(data)) :]
    elif mode == "reframe":  # hostile bytes inside a record, its CRCs recomputed: the protobuf parser sees them
        span = rng.choice(spans)
        record = bytearray(data[span.offset : span.offset + span.length])
        for _ in range(rng.randint(1, 6)):
            at = rng.randrange(min(len(record), 4096)) if rng.random() < 0.5 else rng.randrange(len(record))
            record[at] ^= rng.randrange(1, 256)
        if rng.random() < 0.3:
            del record[rng.randrange(len(record)) :]
        data = bytearray(reframe(bytes(data), span.offset, bytes(record)))
    elif mode == "retag":  # a field's tag given another wire type or number, the CRCs recomputed
        span = rng.choice(spans)
        record = bytearray(data[span.offset : span.offset + span.length])
        found = [(t, d) for t, d in tags(bytes(record)) if record[t] < 0x80]  # one-byte tags
        structure = [t for t, d in found if d < 4]  # of the messages around the values: features may go missing
        positions = structure if rng.random() < 0.7 else [t for t, _ in found]
        for at in rng.sample(positions, k=min(len(positions), rng.randint(1, 3))):
            record[at] = (
                (record[at] & ~7 | rng.choice([0, 1, 2, 3, 5, 6])) if rng.random() < 0.7 else rng.randrange(8, 128)
            )
        data = bytearray(reframe(bytes(data), span.offset, bytes(record)))
    elif mode == "rename":  # a byte of a feature's name flipped, the CRCs recomputed: that feature goes missing
        span = rng.choice(spans)
        record = bytearray(data[span.offset : span.offset + span.length])
        names = [t for t, d in tags(bytes(record)) if d == 2 and record[t] == 0x0A]  # map entry field 1: the name
        at = rng.choice(names)
        size, first = _varint(bytes(record), at + 1)
        record[first + rng.randrange(size)] ^= rng.randrange(1, 128)
        data = bytearray(reframe(bytes(data), span.offset, bytes(record)))
    else:  # a length field rewritten with its CRC: the census walks into the middle of a record
        span = rng.choice(spans)
        head = struct.pack("<Q", max(0, span.length + rng.randint(-200, 200)))
        data[span.offset - 12 : span.offset] = head + struct.pack("<I", masked_crc32c(head))
    shard.write_bytes(bytes(data))
    return f"{mode} {shard.name}"


def kind_of(reason: str) -> str:
    """A failure reason without its paths and numbers, to count the kinds the sweep met."""
    text = re.sub(r"\S*/\S*", "", reason)
    return re.sub(r"\d+", "N", text).strip()[:90]


def _convert_case(args: tuple[str, str]) -> dict[str, Any]:
    """Convert one damaged copy (in a worker process, so that a hang is a timeout, not a stuck test run); what
    each episode converted holds: camera frames, odometry rows, action rows, and whether its labels are there."""
    root, out = args
    try:
        report = convert([Path(root)], Path(out))
    except HuronError as err:
        return {"raised": f"{type(err).__name__}: {err}", "huron": True}
    except BaseException as err:  # noqa: BLE001 - a reader bug: reported to the test
        return {"raised": f"{type(err).__name__}: {err}", "huron": False}
    ds = Dataset(out) if (Path(out) / "manifest.json").is_file() else None
    results = []
    for r in report.results:
        frames, warnings = None, []
        if r.status == "done" and ds is not None:
            meta = ds.episode_meta(r.episode_id)
            frames = (
                meta.counts.frames.get("fisheye", 0),
                meta.counts.rows("odometry"),
                meta.counts.rows("actions"),  # one row per step and action feature (action, action_angle)
                "task" in meta.labels and "episode_metadata/file_path" in meta.labels,
            )
            warnings = list(meta.warnings)
        results.append((r.episode_id, r.status, r.reason, frames, warnings))
    return {"results": results}


def test_random_damage_sweep(tmp_path):
    """40 copies, each with one shard flipped, truncated or re-framed (good CRCs over hostile protobuf: random
    bytes, field tags given another wire type or number, a feature's name): each converts its episodes with all
    their steps and features, or fails them with a huron-data error; nothing else, no hang."""
    rng = random.Random(SEED)
    steps = source_steps()
    cases = []
    for k in range(SWEEP):
        root = copy_rlds(tmp_path, f"c{k:02d}")
        cases.append((k, _damage(rng, root), str(root), str(tmp_path / f"ds{k:02d}")))
    counts = {"all converted": 0, "some episodes failed": 0, "refused": 0}
    reasons: Counter[str] = Counter()
    runs = isolated(_convert_case, [(root, out) for _, _, root, out in cases])
    for (k, how, _, _), got in zip(cases, runs):
        if "raised" in got:
            assert got["huron"], f"case {k} ({how}): {got['raised']}"
            assert "\n" not in got["raised"]
            counts["refused"] += 1
            continue
        failed = 0
        for eid, status, reason, frames, _ in got["results"]:
            if status == "failed":
                failed += 1
                assert "conversion failed:" not in str(reason), f"case {k} ({how}): a raw error: {reason}"
                assert "\n" not in str(reason)
                reasons[kind_of(str(reason))] += 1
                continue
            index = int(eid.rsplit("_", 1)[1])
            want = (steps[index], steps[index], 2 * steps[index], True)
            assert frames == want, f"case {k} ({how}): {eid} has (frames, poses, actions, labels) {frames}, not {want}"
        counts["some episodes failed" if failed else "all converted"] += 1
    print(f"RLDS sweep ({SWEEP} copies, seed {SEED}): {counts}; failed episodes by reason: {dict(reasons)}")
    assert counts["some episodes failed"] > 0 and sum(counts.values()) == SWEEP
