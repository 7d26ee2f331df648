"""Snapshots of a directory for the kill tests: every visible file by relative path (tables as their values,
JSON without the fields that are times or run tokens, other files hashed), and what a run must not leave."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from huron_data.format.io import is_leftover_temp

# fields of the manifest and the other documents that are times (or run tokens, or an export marker's record
# of the run before), not results
TIMES = {"created_ns", "updated_ns", "finished_ns", "failed_ns", "written_ns", "seconds", "run", "previous"}


def untimed(doc: Any) -> Any:
    if isinstance(doc, dict):
        return {k: untimed(v) for k, v in doc.items() if k not in TIMES}
    if isinstance(doc, list):
        return [untimed(v) for v in doc]
    return doc


def file_state(path: Path) -> Any:
    if path.suffix == ".parquet":  # the values (NaN included), not the file's bytes
        table = pq.read_table(path).combine_chunks()
        sink = pa.BufferOutputStream()
        with pa.ipc.new_stream(sink, table.schema) as writer:
            writer.write_table(table)
        return hashlib.sha256(sink.getvalue()).hexdigest()
    if path.suffix == ".json":
        return untimed(json.loads(path.read_text()))
    return hashlib.sha256(path.read_bytes()).hexdigest()


def snapshot(root: Path) -> dict[str, Any]:
    """Every visible file below ``root`` (none when it is not there)."""
    if not root.is_dir():
        return {}
    out = {}
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root)
        if p.is_file() and not any(part.startswith(".") for part in rel.parts):
            out[rel.as_posix()] = file_state(p)
    return out


def leftovers(root: Path) -> list[str]:
    """What a run must not leave: temporary files of atomic writes, staging that is not empty."""
    if not root.is_dir():
        return []
    found = [p.relative_to(root).as_posix() for p in root.rglob("*") if is_leftover_temp(p.name)]
    staging = root / ".staging"
    if staging.is_dir():
        found += [f".staging/{p.relative_to(staging).as_posix()}" for p in staging.rglob("*")]
    return found
