"""The ``export_gnm`` stage: a converted dataset in the training layout of visualnav-transformer.

:data:`GNM` is its :class:`~huron_data.exports.target.ExportTarget`: the plan samples and cuts every episode
(:mod:`~huron_data.exports.gnm.plan`; every usage error comes before the output is touched), the pieces are the
segment folders (:func:`~huron_data.exports.gnm.write.write_segment`, one task each on the one runner; an episode
is listed in the marker once all its segments are in place), and the finish writes the provenance, the configs
and the splits of every exported segment. :func:`run_export_gnm` runs it.
"""

from __future__ import annotations

import math
import os
import shlex
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from huron_data.errors import ProcessingError, UsageError
from huron_data.exports.gnm.options import (
    DEFAULT_IMAGE_SIZES,
    DEFAULT_MAX_RATE,
    DEFAULT_MIN_LENGTH,
    GnmExportOptions,
)
from huron_data.exports.gnm.plan import (
    EpisodeCounts,
    SegmentPlan,
    plan_episode,
    plan_segments,
    split_episodes,
    waypoint_spacing,
)
from huron_data.exports.gnm.view import episode_view, resolve_view
from huron_data.exports.gnm.write import (
    TRAJ_DATA,
    data_config_text,
    datasets_text,
    readme_text,
    remove_stale_segments,
    write_samples,
    write_segment,
    write_splits,
    write_text_atomic,
)
from huron_data.exports.target import (
    EpisodeEntry,
    EpisodeWork,
    ExportPlan,
    ExportReport,
    ExportTarget,
    Finish,
    Piece,
    key_of,
    run_export,
)
from huron_data.format.io import is_durable
from huron_data.runner import Executor
from huron_data.stage import EpisodeResult

if TYPE_CHECKING:
    from huron_data.format.reader import Dataset
    from huron_data.stage import DatasetLike


@dataclass
class SegmentInfo:
    """One exported segment (folder ``name``), on the ``split`` side of its episode."""

    name: str
    episode_id: str
    length: int
    distance_m: float
    start_ns: int
    end_ns: int
    split: str = ""


@dataclass
class GnmExportReport(ExportReport):
    """What an export wrote. ``results``: per dataset episode, ``done`` (``value``: ``counts``, its
    :class:`EpisodeCounts` as a dict, and its ``segments``, ``frames``, ``copied``), ``skipped`` (``unchanged``:
    its segments were already there; else why it was not exported, e.g. no such camera) or ``failed``."""

    stage: ClassVar[str] = "export_gnm"

    name: str = ""
    camera: str = ""
    view: str = "raw"
    views: dict[str, dict[str, Any]] = field(default_factory=dict)  # per episode: its ImageView (to_json)
    rate_hz: float = 0.0
    image_size: tuple[int, int] = (0, 0)
    segments: list[SegmentInfo] = field(default_factory=list)
    spacing_m: float = 0.0
    train: list[str] = field(default_factory=list)
    test: list[str] = field(default_factory=list)
    copied_images: int = 0

    @property
    def frames(self) -> int:
        """Images in the export."""
        return sum(s.length for s in self.segments)

    @property
    def n_segments(self) -> int:
        return len(self.segments)

    @property
    def per_episode(self) -> dict[str, EpisodeCounts]:
        """What sampling and cutting did to each exported episode."""
        return {r.episode_id: EpisodeCounts(**r.value["counts"]) for r in self.exported}

    @property
    def skipped_episodes(self) -> dict[str, str]:
        """Episode -> why it was not exported."""
        return self.left_out

    def lines(self) -> list[str]:
        w, h = self.image_size
        episodes = len(self.exported)
        return [
            f"{self.out}: {self.n_segments} segments from {episodes} episodes ({len(self.done)} written, "
            f"{len(self.unchanged)} unchanged), {self.frames} images ({self.camera} {self.view} {w}x{h}, "
            f"{self.rate_hz:g} Hz), train {len(self.train)} / test {len(self.test)} segments, "
            f"metric_waypoint_spacing {self.spacing_m:.4f} m, {self.seconds:.1f} s",
            f"see {self.out}/README.md for the training config keys",
        ]


def equivalent_command(dataset_root: str | Path, options: GnmExportOptions) -> str:
    """The ``huron-data export`` command line that makes the same export."""
    w, h = options.size
    parts = ["huron-data", "export", str(dataset_root), "--format", "gnm", "-o", str(options.out)]
    parts += ["--camera", options.camera, "--rate", f"{options.rate_hz:g}", "--image-size", f"{w}x{h}"]
    parts += ["--split", f"{options.split:g}", "--seed", str(options.seed), "--workers", str(options.workers)]
    parts += ["--min-length", str(options.min_length), "--stop-speed", f"{options.stop_speed:g}"]
    parts += ["--name", options.name, "--view", options.view]
    if options.view == "front":
        parts += ["--hfov", f"{options.hfov_deg:g}"]
    if options.tolerance_s is not None:
        parts += ["--tolerance", f"{options.tolerance_s:g}"]
    return " ".join(shlex.quote(p) for p in parts)


def camera_rate(ds: Dataset, camera: str) -> float:
    """The default sampling rate: the frame rate of ``camera`` over the dataset (from the median frame
    interval, rounded down to 0.01 Hz unless within 0.001 Hz of the next step), at most
    :data:`DEFAULT_MAX_RATE`.

    Sampling faster than the camera leaves targets without a frame and cuts every segment short.
    """
    intervals = []
    for eid in ds.episode_ids:
        if camera in ds.episode_meta(eid).cameras:
            t = ds.frames(eid, camera)["t_ns"].to_numpy()
            if len(t) > 1:
                intervals.append(np.diff(np.sort(t)))
    steps = np.concatenate(intervals) if intervals else np.zeros(0)
    steps = steps[steps > 0]
    if not len(steps):
        return DEFAULT_MAX_RATE
    fps = 1e9 / float(np.median(steps))
    return min(DEFAULT_MAX_RATE, math.floor(fps * 100 + 0.1) / 100)


# --------------------------------------------------------------------------- the plan


@dataclass
class GnmState:
    """What the finish needs of the plan: the options as resolved (rate, view), every planned episode's
    segments, and the split of the episodes with segments."""

    options: GnmExportOptions
    plans: dict[str, list[SegmentPlan]]
    train: list[str]
    test: list[str]


def _resolve(ds: Dataset, options: GnmExportOptions) -> GnmExportOptions:
    """``options`` with the rate (the camera's) and the view (``auto`` for this camera) decided."""
    cams = ds.cameras()
    if options.camera not in cams:
        raise UsageError(
            f"dataset {ds.root} has no camera {options.camera!r}; it has: {', '.join(cams) or 'none'}; "
            "set the camera option to one of them"
        )
    if options.rate is None:
        options = replace(options, rate=camera_rate(ds, options.camera))
    return replace(options, view=resolve_view(ds, options.camera, options.view))


def _plan(ds: Dataset, options: GnmExportOptions, report: GnmExportReport) -> ExportPlan[GnmState]:
    options = _resolve(ds, options)
    camera, view = options.camera, options.view
    report.name, report.camera, report.view = options.name, camera, view
    report.rate_hz, report.image_size = options.rate_hz, options.size
    if view == "raw" and any(
        ds.episode_meta(e).cameras[camera].model == "dual_fisheye"
        for e in ds.episode_ids
        if camera in ds.episode_meta(e).cameras
    ):
        report.warnings.append(
            f"camera {camera!r} is dual fisheye and exported raw: the training loader's centre crop to 4:3 cuts "
            "across both lenses; view front (the default) gives one forward image"
        )
    works: list[EpisodeWork] = []
    plans: dict[str, list[SegmentPlan]] = {}
    for eid in ds.episode_ids:
        planned = _plan_episode(ds, eid, options, report)
        if planned is not None:
            works.append(planned[0])
            plans[eid] = planned[1]
    segment_episodes = sorted(e for e, segs in plans.items() if segs)
    if not segment_episodes:
        raise ProcessingError(
            f"dataset {ds.root}: no trajectory segment of at least {options.min_length} samples at "
            f"{options.rate_hz:g} Hz with camera {camera!r}; lower min_length or stop_speed, or check that the "
            "episodes have odometry"
        )
    train, test = split_episodes(segment_episodes, options.split, options.seed)
    if not test and options.split < 1.0:
        report.warnings.append(
            f"only {len(segment_episodes)} episode(s) with segments: the test split is empty; "
            "remove the `test:` key from the training config"
        )
    if not train:
        report.warnings.append("the train split is empty (split 0); the export is for evaluation only")
    return ExportPlan(
        works,
        options_key=key_of({k: v for k, v in options.marker_options().items() if k not in ("split", "seed", "name")}),
        options=options.marker_options(),
        state=GnmState(options, plans, train, test),
        command=equivalent_command(ds.root, options),
    )


def _plan_episode(
    ds: Dataset, eid: str, options: GnmExportOptions, report: GnmExportReport
) -> tuple[EpisodeWork, list[SegmentPlan]] | None:
    """One episode sampled and cut (None, and a ``skipped`` result, when it has no such camera)."""
    camera, size = options.camera, options.size
    meta = ds.episode_meta(eid)
    if camera not in meta.cameras:
        have = ", ".join(meta.cameras) or "none"
        report.results.append(EpisodeResult(eid, "skipped", f"no camera {camera!r} (it has: {have})"))
        return None
    frames = ds.frames(eid, camera)
    kept, counts, arrays = plan_episode(
        frames, options.rate_hz, options.tolerance_ns, options.stop_speed, options.min_length
    )
    small_size = meta.cameras[camera].small_size
    use_small = options.view == "raw" and small_size is not None and tuple(small_size) == tuple(size)
    if use_small and frames.num_rows and frames["small_file"].null_count:
        use_small = False
    image_view, warning = episode_view(ds, eid, camera, options.view, options.hfov_deg)
    if warning and kept:
        report.warnings.append(warning)
    report.views[eid] = image_view.to_json()
    segments = plan_segments(eid, kept, arrays, use_small, image_view)
    if counts.frames and not counts.segments:
        report.warnings.append(
            f"episode {eid!r}: no segment of >= {options.min_length} forward-moving samples "
            f"({counts.no_pose} targets without pose, {counts.stops} stops, {counts.backward} backward steps)"
        )
    source_key = key_of(
        meta.task_key,
        use_small,
        asdict(image_view),
        [[p.name, len(p.frame_index)] for p in segments],
        arrays=[a for p in segments for a in (p.frame_index, p.t_ns, p.position, p.yaw)],
    )
    pieces = tuple(Piece((str(ds.root), p, camera, size, options.quality), weight=len(p.frame_index)) for p in segments)
    return EpisodeWork(eid, source_key, pieces, value={"counts": asdict(counts)}), segments


def _present(out: Path, episode_id: str, entry: EpisodeEntry) -> bool:
    return all((out / name / TRAJ_DATA).is_file() for name in entry.value.get("segments", ()))


def _combine(values: list[dict[str, Any]]) -> dict[str, Any]:
    """An episode's marker value from its segments' (:func:`write_segment`'s ``{name, frames, copied, bytes}``)."""
    return {
        "segments": [v["name"] for v in values],
        "frames": sum(int(v["frames"]) for v in values),
        "copied": sum(int(v["copied"]) for v in values),
        "bytes": sum(int(v["bytes"]) for v in values),
    }


# --------------------------------------------------------------------------- the finish


def _finish(f: Finish[GnmExportOptions, GnmExportReport, GnmState]) -> dict[str, Any]:
    """The files around the segments, of every exported episode: stale folders removed, ``samples.parquet``, the
    configs and the README (flushed together), then the splits; the marker's own keys."""
    out, report, state = f.out, f.report, f.state
    options = state.options
    plans = [p for eid in f.exported for p in state.plans[eid]]
    remove_stale_segments(out, {p.name for p in plans})
    side = {e: "train" for e in state.train} | {e: "test" for e in state.test}
    report.segments = [
        SegmentInfo(
            name=p.name,
            episode_id=p.episode_id,
            length=len(p.frame_index),
            distance_m=p.distance_m,
            start_ns=int(p.t_ns[0]),
            end_ns=int(p.t_ns[-1]),
            split=side[p.episode_id],
        )
        for p in plans
    ]
    report.train = [s.name for s in report.segments if s.split == "train"]
    report.test = [s.name for s in report.segments if s.split == "test"]
    report.copied_images = sum(int(entry.value.get("copied", 0)) for entry in f.exported.values())
    report.spacing_m = waypoint_spacing(plans)
    root = Path(f.ds.root)
    write_samples(out, plans, durable=False)
    write_text_atomic(out / "data_config.yaml", data_config_text(options.name, report.spacing_m), durable=False)
    write_text_atomic(out / "datasets.yaml", datasets_text(options.name, out), durable=False)
    readme = readme_text(report, root, f.plan.command, len(f.ds.episode_ids))
    write_text_atomic(out / "README.md", readme, durable=False)
    if is_durable():
        os.sync()  # the files above in one flush, before the splits and the marker that says complete
    write_splits(out, options.name, report.train, report.test)
    report.summary = {
        "segments": len(report.segments),
        "frames": report.frames,
        "episodes": len({p.episode_id for p in plans}),
        "spacing_m": report.spacing_m,
        "copied_images": report.copied_images,
    }
    splits = {"train": report.train, "test": report.test, "train_episodes": state.train, "test_episodes": state.test}
    per_episode = {e: dict(entry.value["counts"]) for e, entry in f.exported.items()}
    return {
        "segments": sorted(p.name for p in plans),
        "splits": splits,
        "counts": {**report.summary, "per_episode": per_episode},
        "images": image_description(f.ds, options, report),
        "skipped_episodes": report.skipped_episodes,
    }


def image_description(ds: Dataset, options: GnmExportOptions, report: GnmExportReport) -> dict[str, Any]:
    """What the exported images are, for the marker: the camera, its model, the view (per episode) and size."""
    camera = options.camera
    models = sorted(
        {ds.episode_meta(e).cameras[camera].model for e in ds.episode_ids if camera in ds.episode_meta(e).cameras}
    )
    w, h = options.size
    out: dict[str, Any] = {
        "camera": camera,
        "camera_models": models,
        "view": options.view,
        "width": w,
        "height": h,
        "per_episode": report.views,
    }
    if options.view == "front":
        f = (w / 2.0) / math.tan(math.radians(options.hfov_deg) / 2.0)
        out["pinhole"] = {"fx": f, "fy": f, "cx": w / 2.0, "cy": h / 2.0, "hfov_deg": options.hfov_deg}
    return out


GNM: ExportTarget[GnmExportOptions, GnmExportReport, GnmState] = ExportTarget(
    name="gnm",
    plan=_plan,
    write=write_segment,
    finish=_finish,
    present=_present,
    combine=_combine,
    unit="frame",
    durable=False,  # images without an fsync each (3-4 ms a file): one flush per 64 MB of episodes instead
)


def run_export_gnm(
    dataset: DatasetLike, options: GnmExportOptions, *, executor: Executor | None = None, progress: bool = True
) -> GnmExportReport:
    """Export ``dataset`` (a path or a :class:`~huron_data.Dataset`) to the visualnav-transformer layout at
    ``options.out``; see the module docstring and docs/EXPORT_GNM.md."""
    return run_export(GNM, dataset, options, GnmExportReport(Path()), executor=executor, progress=progress)


__all__ = [
    "DEFAULT_IMAGE_SIZES",
    "DEFAULT_MAX_RATE",
    "DEFAULT_MIN_LENGTH",
    "GNM",
    "GnmExportOptions",
    "GnmExportReport",
    "SegmentInfo",
    "camera_rate",
    "equivalent_command",
    "run_export_gnm",
]
