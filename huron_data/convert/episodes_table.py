"""``episodes.parquet``: one row per complete episode, built from the typed metadata.

The per-stream count columns are ``n_<table>`` for each table a registered role
writer fills and ``schemas/tables/episodes.yaml`` declares; ``n_frames`` maps
each camera to its frames.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pyarrow as pa

from huron_data.convert.roles.registry import stream_tables
from huron_data.format.io import write_parquet_atomic
from huron_data.format.layout import EPISODES_TABLE
from huron_data.format.meta import EpisodeMeta, Manifest
from huron_data.format.schema import check_table, table_spec


def count_columns() -> dict[str, str]:
    """``n_<table>`` column -> stream table, for the declared columns of the registered writers' tables."""
    declared = set(table_spec("episodes").names)
    return {f"n_{t}": t for t in stream_tables() if f"n_{t}" in declared}


def episode_row(meta: EpisodeMeta, counts: dict[str, str]) -> dict[str, Any]:
    labels = meta.labels
    row: dict[str, Any] = {
        "episode_id": meta.episode_id,
        "sources": [s.name for s in meta.sources],
        "start_ns": meta.start_ns,
        "end_ns": meta.end_ns,
        "duration_s": meta.duration_s,
        "distance_m": meta.distance_m,
        "n_frames": dict(meta.counts.frames),
        "environment": labels.get("environment"),
        "subset": labels.get("subset"),
        "labels_json": json.dumps(labels, sort_keys=True),
    }
    row.update({column: meta.counts.rows(table) for column, table in counts.items()})
    return row


def rebuild_episodes_table(root: Path, manifest: Manifest) -> pa.Table:
    """Rewrite ``episodes.parquet`` from the manifest's complete episodes."""
    counts = count_columns()
    rows = [episode_row(meta, counts) for meta in manifest.iter_complete()]
    schema = table_spec("episodes").arrow_schema()
    table = pa.Table.from_pylist(rows, schema=schema) if rows else schema.empty_table()
    check_table(table, "episodes")
    write_parquet_atomic(Path(root) / EPISODES_TABLE, table)
    return table


__all__ = ["count_columns", "episode_row", "rebuild_episodes_table"]
