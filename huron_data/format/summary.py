"""The figures ``huron-data info`` shows: the paper's Table I and a per-episode table."""

from __future__ import annotations

from typing import Any

from huron_data.format.meta import CameraMeta, Counts, PedestriansSummary
from huron_data.format.reader import Dataset


def camera_summary(cam: CameraMeta) -> dict[str, Any]:
    """What ``info`` says of one camera: its model, size, frame and the model's parameters (lenses with their
    projection and field of view, occlusions, intrinsics), as in ``episode.json``."""
    out: dict[str, Any] = {"model": cam.model, "width": cam.width, "height": cam.height, "frame_id": cam.frame_id}
    if cam.small_size:
        out["small_size"] = list(cam.small_size)
    for k in ("fx", "fy", "cx", "cy", "fov_deg", "mount_height_m"):
        if getattr(cam, k) is not None:
            out[k] = getattr(cam, k)
    if cam.extra.get("D"):
        out["distortion"] = {"model": cam.extra.get("distortion"), "D": list(cam.extra["D"])}
    if cam.lenses is not None:
        out["lenses"] = [dict(x) for x in cam.lenses]
    if cam.occlusions is not None:
        out["occlusions"] = [
            {"lens": o.get("lens"), "what": o.get("what", "robot body"), "vertices": len(o.get("polygon") or [])}
            for o in cam.occlusions
        ]
    return out


def pedestrians_summary(ds: Dataset) -> PedestriansSummary | None:
    """What the pedestrians stage recorded for the dataset (None before it ran)."""
    entry = ds.manifest.derived.get("pedestrians")
    return entry.summary_as(PedestriansSummary) if entry is not None else None


def dataset_summary(ds: Dataset) -> dict[str, Any]:
    """Hours, km, episodes, frames per camera, interactions (once pedestrians ran), the cameras' models (each
    distinct declaration with the episodes that have it), per-episode rows (JSON)."""
    rows: list[dict[str, Any]] = []
    frames = Counts()
    cameras: dict[str, list[dict[str, Any]]] = {}
    for meta in ds.iter_episodes():
        frames.add(Counts(frames=meta.counts.frames))
        for name, cam in meta.cameras.items():
            summary = camera_summary(cam)
            variants = cameras.setdefault(name, [])
            same = next((v for v in variants if v["camera"] == summary), None)
            if same is None:
                variants.append({"camera": summary, "episodes": [meta.episode_id]})
            else:
                same["episodes"].append(meta.episode_id)
        rows.append(
            {
                "episode_id": meta.episode_id,
                "sources": [s.name for s in meta.sources],
                "kind": meta.kind,
                "duration_s": meta.duration_s,
                "distance_m": meta.distance_m,
                "counts": meta.counts.to_json(),
                "roles": {r: b.topic for r, b in meta.roles.items()},
                "cameras": {c: cam.model for c, cam in meta.cameras.items()},
                "labels": dict(meta.labels),
                "warnings": list(meta.warnings),
            }
        )
    derived = ds.manifest.derived
    ped = pedestrians_summary(ds)
    return {
        "dataset": str(ds.root),
        "format_version": ds.format_version,
        "tool_version": ds.manifest.tool_version,
        "episodes": len(rows),
        "failed": ds.failed_episodes,
        "hours": sum(r["duration_s"] for r in rows) / 3600.0,
        "km": sum(r["distance_m"] for r in rows) / 1000.0,
        "interactions": ped.interactions if ped is not None else None,
        "interaction_metrics": ped.metrics.to_json() if ped is not None else None,
        "frames": frames.frames,
        "cameras": cameras,
        "derived": {name: entry.summary for name, entry in derived.items()},
        "per_episode": rows,
    }


__all__ = ["camera_summary", "dataset_summary", "pedestrians_summary"]
