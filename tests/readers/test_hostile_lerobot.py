"""Hostile LeRobot copies, v2.1 and v3.0 (issue 20, item 9): the metadata is not trusted.

Each test copies a committed fixture (written by LeRobot's own writers, tests/peers/write_lerobot.py) into
tmp_path and damages the copy: episode indices that are not numbers or are missing, path templates with
absurd widths or that lead out of the directory (planted files outside would otherwise be read), absurd fps,
truncated Parquet. A bad dataset fails as one input (its episode ``<dir>_metadata``) with one line naming
the file and the field; a damaged data or video file fails the episodes that lie in it, naming the file.
"""

from __future__ import annotations

import json
import random
import shutil
from collections import Counter
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from cli.main import main
from huron_data.convert import ConvertOptions, run_convert
from huron_data.errors import HuronError
from huron_data.format.reader import Dataset
from tests.conftest import DATA
from tests.readers.test_hostile_rlds import isolated, kind_of

NAME = "berkeley_gnm_sac_son"
V21 = DATA / "lerobot_v21" / NAME
V30 = DATA / "lerobot_v30" / NAME
DATA30 = "data/chunk-000/file-000.parquet"
VIDEO30 = "videos/observation.images.image/chunk-000/file-000.mp4"
EPISODES30 = "meta/episodes/chunk-000/file-000.parquet"
STEPS = {
    e["episode_index"]: e["steps"] for e in json.loads((DATA / "lerobot_v30" / "values.json").read_text())["episodes"]
}


def copy_lerobot(tmp_path: Path, source: Path, label: str = "in") -> Path:
    root = tmp_path / label / NAME
    shutil.copytree(source, root)
    return root


def edit_info(root: Path, **changes: Any) -> None:
    path = root / "meta" / "info.json"
    info = json.loads(path.read_text())
    info.update(changes)
    path.write_text(json.dumps(info))


def edit_lines(root: Path, edit: Any) -> None:
    """v2.1: ``edit(rows)`` on meta/episodes.jsonl's rows (dicts), written back one per line."""
    path = root / "meta" / "episodes.jsonl"
    rows = [json.loads(line) for line in path.read_text().splitlines()]
    path.write_text("".join(json.dumps(r) + "\n" for r in edit(rows)))


def edit_episodes30(root: Path, edit: Any) -> None:
    """v3.0: ``edit(rows)`` on the rows of meta/episodes (dicts), written back as Parquet."""
    path = root / EPISODES30
    rows = pq.read_table(path).to_pylist()
    pq.write_table(pa.Table.from_pylist(edit(rows)), path)


def convert(inputs: list[Path], out: Path) -> Any:
    opts = ConvertOptions(inputs=tuple(str(p) for p in inputs), profile="lerobot_sac_son", keep_going=True)
    return run_convert(out, opts, progress=False)


def one_failure(report: Any) -> str:
    assert [(r.episode_id, r.status) for r in report.results] == [(f"{NAME}_metadata", "failed")], [
        (r.episode_id, r.status, r.reason) for r in report.results
    ]
    reason = report.results[0].reason
    assert "\n" not in reason and "Traceback" not in reason
    return reason


def run_cli(args: list[Any], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    out = capsys.readouterr()
    return int(exc.value.code or 0), out.out, out.err


# ----------------------------------------------------------------- v2.1: meta/episodes.jsonl and info.json


def test_v21_an_episode_index_that_is_a_path_is_one_line(tmp_path):
    root = copy_lerobot(tmp_path, V21)
    edit_lines(root, lambda rows: [{**rows[0], "episode_index": "../../etc"}, *rows[1:]])
    reason = one_failure(convert([root], tmp_path / "ds"))
    assert f"{root.resolve()}/meta/episodes.jsonl line 1: episode_index is '../../etc', not a whole number" in reason


def test_v21_a_row_without_episode_index_is_one_line(tmp_path):
    root = copy_lerobot(tmp_path, V21)
    edit_lines(root, lambda rows: [rows[0], {k: v for k, v in rows[1].items() if k != "episode_index"}, rows[2]])
    reason = one_failure(convert([root], tmp_path / "ds"))
    assert "meta/episodes.jsonl line 2 lacks episode_index; restore it from the dataset's source" in reason


def test_v21_duplicate_or_missing_episodes_are_not_silently_dropped(tmp_path):
    twice = copy_lerobot(tmp_path, V21, "twice")
    edit_lines(twice, lambda rows: [rows[0], rows[1], rows[1]])
    assert "line 3 (episode 1): episode_index 1 is listed twice" in one_failure(convert([twice], tmp_path / "ds1"))
    lost = copy_lerobot(tmp_path, V21, "lost")
    edit_lines(lost, lambda rows: rows[:2])
    reason = one_failure(convert([lost], tmp_path / "ds2"))
    assert (
        "meta/info.json: total_episodes is 3 but" in reason
        and "lists 2: the metadata of 1 episodes is missing" in reason
    )


def _convert_case(args: tuple[str, str]) -> dict[str, Any]:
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
        held = None
        if r.status == "done" and ds is not None:
            meta = ds.episode_meta(r.episode_id)
            held = (meta.counts.frames.get("fisheye", 0), meta.counts.rows("odometry"), meta.counts.rows("actions"))
        results.append((r.episode_id, r.status, r.reason, held))
    return {"results": results}


def test_v21_an_absurd_template_width_is_refused_with_flat_memory(tmp_path):
    """{episode_index:0999999999d} made a 1 GB file name (2.9 GB, then MemoryError)."""
    root = copy_lerobot(tmp_path, V21)
    edit_info(root, data_path="data/chunk-{episode_chunk:03d}/episode_{episode_index:0999999999d}.parquet")
    other = copy_lerobot(tmp_path, V21, "attr")  # attribute access, positional fields: not path templates either
    edit_info(other, video_path="videos/{video_key.__class__}/{0}.mp4")
    (got, attr) = isolated(_convert_case, [(str(root), str(tmp_path / "ds")), (str(other), str(tmp_path / "ds2"))])
    assert "raised" not in got, got["raised"]
    ((eid, status, reason, _),) = got["results"]
    assert (eid, status) == (f"{NAME}_metadata", "failed")
    assert "meta/info.json: data_path 'data/chunk-{episode_chunk:03d}/episode_{episode_index:0999" in reason
    assert "formats {episode_index:0999999999d}; only a zero padding of up to 20 digits of an index" in reason
    assert "raised" not in attr, attr["raised"]
    assert "video_path 'videos/{video_key.__class__}/{0}.mp4' uses {video_key.__class__}" in attr["results"][0][2]


def plant_v21(tmp_path: Path) -> Path:
    outside = tmp_path / "outside"
    outside.mkdir()
    for p in V21.rglob("*"):
        if p.suffix in (".parquet", ".mp4"):
            shutil.copy(p, outside / p.name)
    return outside


@pytest.mark.parametrize("key", ["data_path", "video_path"])
@pytest.mark.parametrize("kind", ["absolute", "dotdot"])
def test_v21_paths_outside_the_directory_are_refused(tmp_path, key, kind):
    outside = plant_v21(tmp_path)
    root = copy_lerobot(tmp_path, V21)
    suffix = ".parquet" if key == "data_path" else ".mp4"
    prefix = f"{outside}/" if kind == "absolute" else "../../outside/"
    edit_info(root, **{key: prefix + "episode_{episode_index:06d}" + suffix})
    reason = one_failure(convert([root], tmp_path / "ds"))
    assert f"meta/info.json: {key} '{prefix}episode_{{episode_index:06d}}{suffix}' names" in reason
    assert f"which resolves outside the dataset directory {root.resolve()}" in reason


def test_v21_a_video_path_of_etc_passwd_is_refused(tmp_path):
    root = copy_lerobot(tmp_path, V21)
    edit_info(root, video_path="/etc/passwd")
    assert "video_path '/etc/passwd' names '/etc/passwd' for episode 0" in one_failure(convert([root], tmp_path / "ds"))


def test_a_data_file_symlinked_out_of_the_directory_is_refused(tmp_path):
    outside = plant_v21(tmp_path)
    root = copy_lerobot(tmp_path, V21)
    target = root / "data" / "chunk-000" / "episode_000001.parquet"
    target.unlink()
    target.symlink_to(outside / target.name)
    reason = one_failure(convert([root], tmp_path / "ds"))
    assert "names 'data/chunk-000/episode_000001.parquet' for episode 1, which resolves outside" in reason


@pytest.mark.parametrize(
    "fps, message",
    [
        (1e-9, "fps is 1e-09, not a frame rate in 0.1..1000 frames per second"),
        (1e9, "fps is 1000000000.0, not a frame rate"),
        ("10", "fps is '10', not a frame rate"),
        (float("nan"), "fps is nan, not a frame rate"),
    ],
)
def test_an_absurd_fps_is_refused(tmp_path, fps, message):
    root = copy_lerobot(tmp_path, V21)
    edit_info(root, fps=fps)
    assert message in one_failure(convert([root], tmp_path / "ds"))


# ----------------------------------------------------------------- v3.0


def test_v30_a_truncated_data_file_fails_its_episodes_naming_it(tmp_path, capsys):
    root = copy_lerobot(tmp_path, V30)
    data = root / DATA30
    data.write_bytes(data.read_bytes()[:-200])
    report = convert([root], tmp_path / "ds")  # was a raw ArrowInvalid out of convert
    assert [r.status for r in report.results] == ["failed"] * 3
    for r in report.results:
        assert r.reason.startswith(f"{root.resolve() / DATA30} could not be read as Parquet (")
        assert "download the file again" in r.reason and "\n" not in r.reason
    code, _, err = run_cli(["convert", root, "-o", tmp_path / "cli", "-q", "--keep-going"], capsys)
    assert code == 1 and "Traceback" not in err
    assert len([line for line in err.splitlines() if line.startswith("FAILED") and DATA30 in line]) == 3


def plant_v30(tmp_path: Path) -> Path:
    outside = tmp_path / "outside"
    for rel in (DATA30, VIDEO30):
        (outside / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(V30 / rel, outside / rel)
    return outside


@pytest.mark.parametrize(
    "key, value",
    [
        ("data_path", "../../outside/data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"),
        ("data_path", "{OUT}/data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"),
        ("video_path", "../../outside/videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"),
        ("video_path", "{OUT}/videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"),
    ],
)
def test_v30_paths_outside_the_directory_are_refused(tmp_path, key, value):
    """v3.0 converted an episode from a planted Parquet file."""
    outside = plant_v30(tmp_path)
    root = copy_lerobot(tmp_path, V30)
    (root / (DATA30 if key == "data_path" else VIDEO30)).unlink()
    edit_info(root, **{key: value.replace("{OUT}", str(outside))})
    reason = one_failure(convert([root], tmp_path / "ds"))
    assert f"meta/info.json: {key} " in reason and "which resolves outside the dataset directory" in reason


def test_v30_episode_rows_are_type_checked_and_cross_checked(tmp_path):
    cases = [
        (lambda r: {**r, "episode_index": -1}, "row 0: episode_index is -1, not a whole number"),
        (lambda r: {**r, "length": 19}, "dataset_from_index 0 .. dataset_to_index 20 is 20 frames, its length says 19"),
        (lambda r: {**r, "tasks": "navigate"}, "tasks is 'navigate', not a list of texts"),  # every row: one type
        (
            lambda r: {**r, "videos/observation.images.image/from_timestamp": float("nan")},
            "videos/observation.images.image/from_timestamp is nan, not a time",
        ),
        (
            lambda r: {**r, "videos/observation.images.image/to_timestamp": -1.0},
            "videos/observation.images.image/to_timestamp is -1.0, not a time",
        ),
        (lambda r: {**r, "data/file_index": None}, "data/file_index is None, not a whole number"),
    ]
    for k, (edit, message) in enumerate(cases):
        root = copy_lerobot(tmp_path, V30, f"case{k}")
        if "tasks" in message:
            edit_episodes30(root, lambda rows, edit=edit: [edit(r) for r in rows])
        else:
            edit_episodes30(root, lambda rows, edit=edit: [edit(rows[0]), *rows[1:]])
        reason = one_failure(convert([root], tmp_path / f"ds{k}"))
        assert f"{EPISODES30} row 0" in reason and message in reason, reason
    root = copy_lerobot(tmp_path, V30, "dropped")
    edit_episodes30(root, lambda rows: [{k: v for k, v in r.items() if k != "dataset_to_index"} for r in rows])
    assert "lacks column dataset_to_index" in one_failure(convert([root], tmp_path / "ds_dropped"))


def test_one_bad_dataset_does_not_spoil_the_other_inputs(tmp_path):
    good = copy_lerobot(tmp_path, V30, "good")
    bad = copy_lerobot(tmp_path, V30, "bad")
    (bad / EPISODES30).write_bytes((bad / EPISODES30).read_bytes()[:1000])
    report = convert([bad, good], tmp_path / "ds")
    status = sorted((r.status, r.episode_id) for r in report.results)
    assert [s for s, _ in status] == ["done"] * 3 + ["failed"], status
    (failed,) = report.failed
    assert failed.episode_id == f"{NAME}_metadata" and f"{EPISODES30} could not be read as Parquet" in failed.reason


# ----------------------------------------------------------------- the random-damage sweep

SWEEP = 40
SEED = 20


def _damage(rng: random.Random, root: Path) -> str:
    rel = rng.choice([DATA30, DATA30, VIDEO30, VIDEO30, EPISODES30])
    path = root / rel
    data = bytearray(path.read_bytes())
    mode = rng.choice(["flip", "truncate"])
    if mode == "flip":
        for _ in range(rng.randint(1, 8)):
            data[rng.randrange(len(data))] ^= rng.randrange(1, 256)
    else:
        del data[rng.randrange(len(data)) :]
    path.write_bytes(bytes(data))
    return f"{mode} {rel}"


def test_random_damage_sweep(tmp_path):
    """40 copies of the v3.0 fixture, each with its data Parquet, its video or its episodes Parquet flipped or
    truncated: each episode converts with all its steps (frames, poses, actions) or fails with a huron-data
    error naming the file; nothing else, no hang."""
    rng = random.Random(SEED)
    cases = []
    for k in range(SWEEP):
        root = copy_lerobot(tmp_path, V30, f"c{k:02d}")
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
        for eid, status, reason, held in got["results"]:
            if status == "failed":
                failed += 1
                assert "conversion failed:" not in str(reason), f"case {k} ({how}): a raw error: {reason}"
                assert "\n" not in str(reason)
                reasons[kind_of(str(reason))] += 1
                continue
            n = STEPS[int(eid.rsplit("_", 1)[1])]
            assert held == (n, n, n), f"case {k} ({how}): {eid} holds (frames, poses, actions) {held}, not {n}"
        counts["some episodes failed" if failed else "all converted"] += 1
    print(f"LeRobot v3.0 sweep ({SWEEP} copies, seed {SEED}): {counts}; failed episodes by reason: {dict(reasons)}")
    assert counts["some episodes failed"] > 0 and sum(counts.values()) == SWEEP
