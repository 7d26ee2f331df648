"""The pedestrian stage: every episode through :func:`~.extract.extract_episode` on the one runner.

``run_pedestrians`` is :func:`huron_data.stage.run_episode_stage` with the
per-episode task :func:`pedestrians_episode_task` (extract, then write the
``pedestrians`` and ``detections`` tables); each result is recorded in
``derived.pedestrians`` of the manifest as it arrives, and episodes already
processed with the same options are skipped unless ``options.force``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, ClassVar

from huron_data.format.reader import Dataset
from huron_data.processors.pedestrians.detectors import Detector
from huron_data.processors.pedestrians.extract import detector_for, episode_sources, extract_episode
from huron_data.processors.pedestrians.options import PedestriansOptions, resolve_detector
from huron_data.runner import Executor, make_executor
from huron_data.stage import EpisodeStage, StageReport, run_options_stage, threads_per_worker

STAGE_NAME = "pedestrians"
TABLES = ("pedestrians", "detections")


def dataset_summary(episodes: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """Pooled summary over the episodes of ``derived.pedestrians``."""
    eps = list(episodes.values())

    def pooled(s: str, n: str) -> float | None:
        tot = sum(e.get(n, 0) for e in eps)
        return sum(e.get(s, 0.0) for e in eps) / tot if tot else None

    sources: list[str] = []
    for e in eps:
        for s in e.get("sources", []):
            if s not in sources:
                sources.append(s)
    tracks_from: dict[str, int] = {}  # what produced the tracks -> episodes
    for e in eps:
        what = e.get("tracks_from") or f"{e.get('detector')}: {e.get('image_detector') or 'LiDAR legs'}"
        tracks_from[what] = tracks_from.get(what, 0) + 1
    return {
        "interactions": int(sum(e.get("interactions", 0) for e in eps)),
        "tracks": int(sum(e.get("tracks", 0) for e in eps)),
        "track_seconds": float(sum(e.get("track_seconds", 0.0) for e in eps)),
        "metrics": {
            "mean_distance_m": pooled("distance_sum", "distance_n"),
            "box_area_px2": pooled("area_sum", "area_n"),
            "center_offset_px": pooled("offset_sum", "offset_n"),
        },
        "sources": sources,
        "tracks_from": tracks_from,
        "episodes": len(eps),
    }


_DETECTORS: dict[tuple, Detector] = {}  # per process: a model is loaded once for all its episodes


def _detector(options: PedestriansOptions) -> Detector:
    key = (options.key, options.ssdlite_runtime, options.threads)
    det = _DETECTORS.get(key)
    if det is None:
        det = _DETECTORS[key] = detector_for(options)
    return det


def pedestrians_episode_task(root: str, episode: str, options: PedestriansOptions) -> dict[str, Any]:
    """One task of the stage: extract the pedestrians of ``episode`` and write its two tables; returns the summary."""
    import cv2

    cv2.setNumThreads(max(1, options.threads or 1))
    ds = Dataset(root)
    det = _detector(options) if options.image_detector and episode_sources(ds, episode, options)["cameras"] else None
    out = extract_episode(ds, episode, options, detector=det)
    ds.write_table("pedestrians", out["pedestrians"], episode)
    ds.write_table("detections", out["detections"], episode)
    return out["summary"]


def _tables_present(ds: Dataset, episode: str) -> bool:
    return all(ds.has_table(name, episode) for name in TABLES)


PEDESTRIANS_STAGE = EpisodeStage(
    name=STAGE_NAME,
    work=pedestrians_episode_task,
    is_done=_tables_present,
    summarize=dataset_summary,
    reads=lambda options: [p for p in (options.weights, options.onnx) if p],
)


@dataclass
class PedestriansReport(StageReport):
    """Per episode ``done`` / ``skipped`` (already processed) / ``failed``, each ``value`` that episode's summary;
    ``summary`` the pooled one recorded under ``derived.pedestrians``; ``warnings`` e.g. the ssdlite fallback."""

    stage: ClassVar[str] = STAGE_NAME

    @property
    def episodes(self) -> dict[str, dict[str, Any]]:
        """Episode id -> its summary, for the episodes done or skipped as already processed in this run."""
        return {r.episode_id: r.value for r in self.results if r.value}

    def lines(self) -> list[str]:
        s = self.summary
        m = s.get("metrics", {})

        def fmt(v: float | None, spec: str) -> str:
            return "n/a" if v is None else format(v, spec)

        return [
            f"episodes {s.get('episodes', 0)}  tracks {s.get('tracks', 0)}  "
            f"interactions {s.get('interactions', 0)}  sources {', '.join(s.get('sources', [])) or 'none'}",
            f"Table IV  distance {fmt(m.get('mean_distance_m'), '.2f')} m  "
            f"area {fmt(m.get('box_area_px2'), '.0f')} px^2  offset {fmt(m.get('center_offset_px'), '.1f')} px",
        ]


def _uses_a_camera(ds: Dataset, options: PedestriansOptions) -> bool:
    """Whether an episode to process has a camera the image detector would run on."""
    if options.image_detector is None:
        return False
    wanted = {"spherical", "fisheye"} if options.camera == "both" else {options.camera}
    complete = set(ds.episode_ids)
    return any(wanted & set(ds.cameras(e)) for e in (options.episodes or ds.episode_ids) if e in complete)


def run_pedestrians(
    dataset: Dataset | str | Path,
    options: PedestriansOptions,
    *,
    executor: Executor | None = None,
    progress: bool = True,
) -> PedestriansReport:
    """Pedestrian tracks for every complete episode of ``dataset`` (or ``options.episodes``).

    Runs on ``executor`` (default: ``options.workers`` local processes, each with ``options.threads`` OpenCV /
    ONNX Runtime threads, by default the CPUs shared out). The camera detector is settled first
    (:func:`~.options.resolve_detector`): ``ssdlite`` without its weights stops here with what to install,
    ``ssdlite-or-hog`` falls back with a note in ``report.warnings``. An episode that cannot be processed is a
    ``failed`` result; ``report.raise_for_failures()`` turns that into an error.
    """
    ds = dataset if isinstance(dataset, Dataset) else Dataset(dataset)
    report = PedestriansReport(ds.root)
    options, notes = resolve_detector(options, needs_camera=_uses_a_camera(ds, options))
    report.warnings.extend(notes)
    executor = executor or make_executor("local", options.workers)
    if options.threads is None:
        options = replace(options, threads=threads_per_worker(executor))
    run_options_stage(PEDESTRIANS_STAGE, ds, options, report, executor=executor, progress=progress)
    return report
