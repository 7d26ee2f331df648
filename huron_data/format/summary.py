"""The figures ``huron-data info`` shows: the paper's Table I and a per-episode table."""

from __future__ import annotations

from typing import Any

from huron_data.format.meta import Counts
from huron_data.format.reader import Dataset


def dataset_summary(ds: Dataset) -> dict[str, Any]:
    """Hours, km, episodes, frames per camera, interactions (once pedestrians ran), per-episode rows (JSON)."""
    rows: list[dict[str, Any]] = []
    frames = Counts()
    for meta in ds.iter_episodes():
        frames.add(Counts(frames=meta.counts.frames))
        rows.append(
            {
                "episode_id": meta.episode_id,
                "sources": [s.name for s in meta.sources],
                "kind": meta.kind,
                "duration_s": meta.duration_s,
                "distance_m": meta.distance_m,
                "counts": meta.counts.to_json(),
                "roles": {r: b.topic for r, b in meta.roles.items()},
                "labels": dict(meta.labels),
                "warnings": list(meta.warnings),
            }
        )
    derived = ds.manifest.derived
    ped = derived["pedestrians"].summary if "pedestrians" in derived else {}
    return {
        "dataset": str(ds.root),
        "format_version": ds.format_version,
        "tool_version": ds.manifest.tool_version,
        "episodes": len(rows),
        "failed": ds.failed_episodes,
        "hours": sum(r["duration_s"] for r in rows) / 3600.0,
        "km": sum(r["distance_m"] for r in rows) / 1000.0,
        "interactions": ped.get("interactions"),
        "interaction_metrics": ped.get("metrics"),
        "frames": frames.frames,
        "derived": {name: entry.summary for name, entry in derived.items()},
        "per_episode": rows,
    }


__all__ = ["dataset_summary"]
