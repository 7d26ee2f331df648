"""``huron-data validate``: check a dataset against its manifest and declared schemas.

Every problem is collected, then reported at once.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

import pyarrow.parquet as pq

from huron_data.errors import DatasetError, SchemaError
from huron_data.format.images import file_checksum, message_data_offsets
from huron_data.format.layout import EPISODE_META, EPISODES_TABLE, episode_dir
from huron_data.format.meta import CHECKSUM_NAME, EpisodeMeta, Manifest
from huron_data.format.schema import schema_problems, table_spec

# tables processors may add to an episode, checked against their declarations when present
PROCESSOR_TABLES = ("pedestrians", "detections", "graph_nodes", "graph_edges", "graph_tags")


def validate_dataset(
    root: Path | str, checksums: bool = True, progress: Callable[[str], None] | None = None
) -> list[str]:
    """All problems found in the dataset at ``root`` (empty when it is sound)."""
    root = Path(root)
    try:
        manifest = Manifest.load(root)
    except DatasetError as err:
        return [str(err)]
    problems: list[str] = []
    complete = manifest.complete_ids
    for entry in manifest.iter_complete():
        eid = entry.episode_id
        edir = episode_dir(root, eid)
        where = f"episode {eid}"
        if not edir.is_dir():
            problems.append(f"{where}: listed complete but {edir} is missing; re-run `huron-data convert`")
            continue
        try:
            meta = EpisodeMeta.load(edir / EPISODE_META)
        except DatasetError as err:
            cause = err.__cause__ or err
            problems.append(f"{where}: {EPISODE_META} missing or unreadable ({type(cause).__name__}: {cause})")
            continue
        problems.extend(_check_episode(edir, meta, entry, where, checksums))
        if progress is not None:
            progress(eid)
    ep_path = root / EPISODES_TABLE
    if complete:
        if not ep_path.is_file():
            problems.append(f"{EPISODES_TABLE} is missing")
        else:
            t = pq.read_table(ep_path)
            problems.extend(schema_problems(t.schema, "episodes"))
            if sorted(t["episode_id"].to_pylist()) != complete:
                problems.append(
                    f"{EPISODES_TABLE} lists {t.num_rows} episodes, the manifest {len(complete)} complete ones"
                )
    return problems


def _check_episode(edir: Path, meta: EpisodeMeta, entry: EpisodeMeta, where: str, checksums: bool) -> list[str]:
    problems = []
    if meta.task_key != entry.task_key:
        problems.append(f"{where}: {EPISODE_META} does not belong to the manifest's conversion (task_key differs)")
    for rel, info in meta.files.items():
        path = edir / rel
        if not path.is_file():
            problems.append(f"{where}: file {rel} is missing")
        elif path.stat().st_size != info.size:
            problems.append(f"{where}: file {rel} has {path.stat().st_size} bytes, expected {info.size}")
        elif checksums and file_checksum(path) != info.xxh3_128:
            problems.append(f"{where}: file {rel} fails its {CHECKSUM_NAME} checksum (corrupted or modified)")
    for table in meta.tables:
        path = edir / f"{table}.parquet"
        try:
            pf = pq.ParquetFile(path)
        except (OSError, ValueError) as err:
            problems.append(f"{where}: {table}.parquet unreadable ({err})")
            continue
        problems.extend(schema_problems(pf.schema_arrow, table, where))
        rows = pf.metadata.num_rows
        if table in meta.counts.tables and rows != meta.counts.rows(table):
            problems.append(f"{where}: {table} has {rows} rows, manifest says {meta.counts.rows(table)}")
    for name in PROCESSOR_TABLES:
        path = edir / f"{name}.parquet"
        if path.is_file():
            try:
                table_spec(name)
                problems.extend(schema_problems(pq.ParquetFile(path).schema_arrow, name, where))
            except (OSError, ValueError, SchemaError) as err:
                problems.append(f"{where}: {name}.parquet cannot be checked ({err})")
    problems.extend(_check_frames(edir, meta, where))
    return problems


def _indexed_starts(path: Path, where: str, problems: list[str]) -> list[int] | None:
    """Message data offsets of the image file's one channel, from its own MCAP indexes."""
    try:
        return message_data_offsets(path, 1)
    except (DatasetError, OSError, ValueError, struct.error) as err:
        problems.append(f"{where}: {path.name}: MCAP indexes unreadable ({err})")
        return None


def _check_frames(edir: Path, meta: EpisodeMeta, where: str) -> list[str]:
    problems = []
    path = edir / "frames.parquet"
    if not path.is_file():
        return [f"{where}: frames.parquet is missing"]
    frames = pq.read_table(path)
    cameras = frames["camera"].to_pylist()
    for cam in meta.cameras:
        n = sum(1 for c in cameras if c == cam)
        if n != meta.counts.frames.get(cam, 0):
            problems.append(f"{where}: frames has {n} rows for {cam}, manifest says {meta.counts.frames.get(cam, 0)}")
    sizes: dict[str, int] = {}
    handles: dict[str, BinaryIO] = {}
    indexed: dict[str, list[int] | None] = {}
    index_pos: dict[str, int] = {}
    try:
        for kind in ("image", "small"):
            files = frames[f"{kind}_file"].to_pylist()
            offs = frames[f"{kind}_offset"].to_pylist()
            lens = frames[f"{kind}_length"].to_pylist()
            fmts = frames["image_format"].to_pylist() if kind == "image" else ["jpeg"] * len(files)
            for i, (rel, off, ln, fmt) in enumerate(zip(files, offs, lens, fmts)):
                if rel is None:
                    continue
                p = edir / rel
                if rel not in sizes:
                    if not p.is_file():
                        problems.append(f"{where}: image file {rel} is missing")
                        sizes[rel] = -1
                        continue
                    sizes[rel] = p.stat().st_size
                    handles[rel] = open(p, "rb")
                if sizes[rel] < 0:
                    continue
                if off < 0 or off + ln > sizes[rel]:
                    problems.append(f"{where}: frame row {i} points past the end of {rel}")
                    continue
                starts = indexed.setdefault(rel, _indexed_starts(p, where, problems))
                k = index_pos.get(rel, 0)
                index_pos[rel] = k + 1
                if starts is not None and (
                    k >= len(starts) or not starts[k] < off or (k + 1 < len(starts) and off + ln > starts[k + 1])
                ):
                    problems.append(
                        f"{where}: frame row {i} does not lie in message {k} of {rel} per the MCAP message index"
                    )
                f = handles[rel]
                f.seek(off)
                head = f.read(2)
                f.seek(off + ln - 2)
                tail = f.read(2)
                if fmt == "jpeg" and (head != b"\xff\xd8" or tail != b"\xff\xd9"):
                    problems.append(f"{where}: frame row {i} in {rel} at {off} is not a complete JPEG")
    finally:
        for f in handles.values():
            f.close()
    return problems
