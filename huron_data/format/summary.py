"""The figures ``huron-data info`` shows: the paper's Table I and a per-episode table."""

from __future__ import annotations

from huron_data.format.reader import Dataset


def dataset_summary(ds: Dataset) -> dict:
    """Hours, km, episodes, frames per camera, interactions (once pedestrians ran), per-episode rows."""
    rows = []
    frames: dict[str, int] = {}
    for eid in ds.episode_ids:
        meta = ds.episode_meta(eid)
        c = meta.get("counts", {})
        for k, v in c.items():
            if k.startswith("frames_"):
                frames[k[7:]] = frames.get(k[7:], 0) + v
        rows.append(
            {
                "episode_id": eid,
                "sources": [s["name"] for s in meta.get("sources", [])],
                "kind": meta.get("kind"),
                "duration_s": meta.get("duration_s", 0.0),
                "distance_m": meta.get("distance_m", 0.0),
                "counts": c,
                "roles": {r: b["topic"] for r, b in meta.get("roles", {}).items()},
                "labels": meta.get("labels", {}),
                "warnings": meta.get("warnings", []),
            }
        )
    derived = ds.manifest.get("derived", {})
    ped = derived.get("pedestrians", {}) or {}
    return {
        "dataset": str(ds.root),
        "format_version": ds.format_version,
        "tool_version": ds.manifest.get("tool", {}).get("version"),
        "episodes": len(rows),
        "failed": ds.failed_episodes,
        "hours": sum(r["duration_s"] for r in rows) / 3600.0,
        "km": sum(r["distance_m"] for r in rows) / 1000.0,
        "interactions": ped.get("summary", {}).get("interactions"),
        "interaction_metrics": ped.get("summary", {}).get("metrics"),
        "frames": frames,
        "derived": {k: (v.get("summary") if isinstance(v, dict) else v) for k, v in derived.items()},
        "per_episode": rows,
    }
