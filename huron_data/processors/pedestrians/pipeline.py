"""The pedestrian stage: every episode through :func:`~.extract.extract_episode` on the one runner.

``run_pedestrians`` is :func:`huron_data.stage.run_episode_stage` with the
per-episode task :func:`pedestrians_episode_task` (extract, then write the
``pedestrians`` and ``detections`` tables); each result is recorded in
``derived.pedestrians`` of the manifest as it arrives, and episodes already
processed with the same options are skipped unless ``options.force``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import ClassVar

from huron_data.format.meta import PedestriansEpisodeResult, PedestriansSummary, TableIVMetrics
from huron_data.format.reader import Dataset
from huron_data.processors.pedestrians.detectors import Detector
from huron_data.processors.pedestrians.extract import detector_for, episode_sources, extract_episode
from huron_data.processors.pedestrians.options import PedestriansOptions, resolve_detector
from huron_data.runner import Executor, make_executor
from huron_data.stage import EpisodeStage, StageReport, run_options_stage, threads_per_worker

STAGE_NAME = "pedestrians"
TABLES = ("pedestrians", "detections")


def dataset_summary(episodes: Mapping[str, PedestriansEpisodeResult]) -> PedestriansSummary:
    """Pooled summary over the episodes of ``derived.pedestrians``."""
    eps = list(episodes.values())

    def pooled(total: float, n: int) -> float | None:
        return total / n if n else None

    sources: list[str] = []
    for e in eps:
        for s in e.sources:
            if s not in sources:
                sources.append(s)
    tracks_from: dict[str, int] = {}  # what produced the tracks -> episodes
    for e in eps:
        what = e.tracks_from or f"{e.detector}: {e.image_detector or 'LiDAR legs'}"
        tracks_from[what] = tracks_from.get(what, 0) + 1
    return PedestriansSummary(
        interactions=int(sum(e.interactions for e in eps)),
        tracks=int(sum(e.tracks for e in eps)),
        track_seconds=float(sum(e.track_seconds for e in eps)),
        metrics=TableIVMetrics(
            mean_distance_m=pooled(sum(e.distance_sum for e in eps), sum(e.distance_n for e in eps)),
            box_area_px2=pooled(sum(e.area_sum for e in eps), sum(e.area_n for e in eps)),
            center_offset_px=pooled(sum(e.offset_sum for e in eps), sum(e.offset_n for e in eps)),
        ),
        sources=tuple(sources),
        tracks_from=tracks_from,
        episodes=len(eps),
    )


_DETECTORS: dict[tuple, Detector] = {}  # per process: a model is loaded once for all its episodes


def _detector(options: PedestriansOptions) -> Detector:
    key = (options.key, options.ssdlite_runtime, options.threads)
    det = _DETECTORS.get(key)
    if det is None:
        det = _DETECTORS[key] = detector_for(options)
    return det


def pedestrians_episode_task(root: str, episode: str, options: PedestriansOptions) -> PedestriansEpisodeResult:
    """One task of the stage: extract the pedestrians of ``episode`` and write its two tables; returns its result."""
    import cv2

    cv2.setNumThreads(max(1, options.threads or 1))
    ds = Dataset(root)
    det = _detector(options) if options.image_detector and episode_sources(ds, episode, options)["cameras"] else None
    out = extract_episode(ds, episode, options, detector=det)
    ds.write_table("pedestrians", out.pedestrians, episode)
    ds.write_table("detections", out.detections, episode)
    return out.result


def _tables_present(ds: Dataset, episode: str) -> bool:
    return all(ds.has_table(name, episode) for name in TABLES)


PEDESTRIANS_STAGE = EpisodeStage(
    name=STAGE_NAME,
    work=pedestrians_episode_task,
    is_done=_tables_present,
    summarize=dataset_summary,
    reads=lambda options: [p for p in (options.weights, options.onnx) if p],
    result_type=PedestriansEpisodeResult,
    summary_type=PedestriansSummary,
)


@dataclass
class PedestriansReport(StageReport[PedestriansSummary]):
    """Per episode ``done`` / ``skipped`` (already processed) / ``failed``, each ``value`` that episode's result;
    ``summary`` the pooled one recorded under ``derived.pedestrians``; ``warnings`` e.g. the ssdlite fallback."""

    stage: ClassVar[str] = STAGE_NAME

    summary: PedestriansSummary = field(default_factory=PedestriansSummary)

    @property
    def episodes(self) -> dict[str, PedestriansEpisodeResult]:
        """Episode id -> its result, for the episodes done or skipped as already processed in this run."""
        return {r.episode_id: r.value for r in self.results if isinstance(r.value, PedestriansEpisodeResult)}

    def lines(self) -> list[str]:
        s = self.summary
        m = s.metrics

        def fmt(v: float | None, spec: str) -> str:
            return "n/a" if v is None else format(v, spec)

        return [
            f"episodes {s.episodes}  tracks {s.tracks}  interactions {s.interactions}  "
            f"sources {', '.join(s.sources) or 'none'}",
            f"Table IV  distance {fmt(m.mean_distance_m, '.2f')} m  "
            f"area {fmt(m.box_area_px2, '.0f')} px^2  offset {fmt(m.center_offset_px, '.1f')} px",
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
