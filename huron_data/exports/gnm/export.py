"""The ``export_gnm`` stage: a converted dataset in the training layout of visualnav-transformer.

:func:`run_export_gnm` plans everything first (:mod:`~huron_data.exports.gnm.plan`; every usage
error comes before the output is touched), then writes one task per segment on the one runner
(:mod:`~huron_data.exports.gnm.write`), then the provenance, the splits and the marker.
"""

from __future__ import annotations

import math
import os
import shlex
import time
from contextlib import closing
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from huron_data import __version__
from huron_data.errors import ProcessingError, UsageError
from huron_data.exports.gnm.plan import (
    EpisodeCounts,
    SegmentPlan,
    plan_episode,
    plan_segments,
    split_episodes,
    waypoint_spacing,
)
from huron_data.exports.gnm.view import DEFAULT_HFOV_DEG, DEFAULT_VIEW_SIZES, VIEWS, episode_view, resolve_view
from huron_data.exports.gnm.write import (
    JPEG_QUALITY,
    MARKER,
    check_output,
    data_config_text,
    datasets_text,
    readme_text,
    remove_stale_segments,
    write_samples,
    write_segment,
    write_splits,
    write_text_atomic,
)
from huron_data.format.io import remove_leftover_temps, remove_tree, write_json_atomic
from huron_data.format.layout import MANIFEST, STAGING_DIR
from huron_data.format.manifest import writer_lock
from huron_data.format.versions import EXPORT
from huron_data.runner import Executor, Task, make_executor, run_tasks
from huron_data.stage import EpisodeResult, StageOptions, StageReport, how

# their process_data_utils IMAGE_SIZE (160, 120), 4:3 like the fisheye; a raw spherical frame keeps its 2:1
# aspect at the paper's policy size (their loader centre-crops to 4:3); the views of a 360 camera have their own
# (view.DEFAULT_VIEW_SIZES: front 160x120, front_lens 128x128)
DEFAULT_IMAGE_SIZES = {"fisheye": (160, 120), "spherical": (256, 128)}
# 15 samples give one training sample in every released config: ViNT/GNM need
# context 5 + horizon 5 + end_slack 3 + 1, NoMaD context 3 + horizon 8 + end_slack 3 + 1
DEFAULT_MIN_LENGTH = 15
# the default sampling rate: the camera's frame rate, at most this (Hz)
DEFAULT_MAX_RATE = 4.0


@dataclass(frozen=True)
class GnmExportOptions(StageOptions):
    """What to export and where: ``out`` (new, empty, or an earlier gnm export), the ``camera`` role sampled at
    ``rate`` Hz (default: the camera's frame rate in the dataset, at most 4 Hz), as ``view`` (what of a 360
    degree camera each image is, :mod:`~huron_data.exports.gnm.view`: ``auto`` = ``front`` for a dual-fisheye
    camera, a perspective view ``hfov_deg`` wide looking forward; ``raw`` = the stored frame, the default for every
    other camera; ``front_lens`` = the forward lens's circle), at ``image_size`` (W, H) or "WxH" (default 160x120
    fisheye and front view, 256x128 raw spherical, 128x128 front lens).

    ``split`` is the training share of episodes (shuffled with ``seed``); segments shorter than ``min_length``
    samples are dropped; a step slower than ``stop_speed`` m/s cuts a segment; ``tolerance_s`` is the largest gap
    between a sample time and its frame (default half a period); ``name`` is the dataset key in their configs
    (``sacson`` is already in them); ``quality`` the JPEG quality of resized images.
    """

    out: Path
    camera: str = "fisheye"
    rate: float | None = None
    image_size: tuple[int, int] | None = None
    split: float = 0.8
    seed: int = 0
    min_length: int = DEFAULT_MIN_LENGTH
    stop_speed: float = 0.05
    tolerance_s: float | None = None
    name: str = "sacson"
    quality: int = JPEG_QUALITY
    view: str = "auto"
    hfov_deg: float = DEFAULT_HFOV_DEG
    workers: int = how(1)

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", Path(self.out))
        size: Any = self.image_size
        if isinstance(size, str):
            w, sep, h = size.lower().partition("x")
            if not sep or not w.isdigit() or not h.isdigit():
                self.fail("image_size", f"must be WxH, e.g. 160x120, not {size!r}")
            size = (int(w), int(h))
        if isinstance(size, list):
            size = tuple(size)
        object.__setattr__(self, "image_size", size)
        super().__post_init__()

    def validate(self) -> None:
        if not isinstance(self.camera, str) or not self.camera:
            self.fail("camera", f"must be a camera role such as fisheye, not {self.camera!r}")
        if self.rate is not None and (not _number(self.rate) or not self.rate > 0):
            self.fail("rate", f"must be positive (Hz), not {self.rate!r}")
        size = self.image_size
        if size is not None and not (
            isinstance(size, tuple) and len(size) == 2 and all(_whole(v) and v >= 1 for v in size)
        ):
            self.fail("image_size", f"must be (W, H) or WxH with positive W and H, e.g. 160x120, not {size!r}")
        if not _number(self.split) or not 0.0 <= self.split <= 1.0:
            self.fail("split", f"must lie in [0, 1] (the training share of episodes), not {self.split!r}")
        if not _whole(self.seed):
            self.fail("seed", f"must be a whole number, not {self.seed!r}")
        if not _whole(self.min_length) or self.min_length < 1:
            self.fail("min_length", f"must be at least 1 sample, not {self.min_length!r}")
        if not _number(self.stop_speed) or not self.stop_speed >= 0:
            self.fail("stop_speed", f"must be >= 0 m/s, not {self.stop_speed!r}")
        if self.tolerance_s is not None and (not _number(self.tolerance_s) or not self.tolerance_s >= 0):
            self.fail("tolerance_s", f"must be >= 0 s, not {self.tolerance_s!r}")
        if not isinstance(self.name, str) or not self.name or "/" in self.name or self.name.startswith("."):
            self.fail("name", f"{self.name!r} must be a plain dataset name such as sacson")
        if not _whole(self.quality) or not 1 <= self.quality <= 100:
            self.fail("quality", f"must be a JPEG quality in 1..100, not {self.quality!r}")
        if self.view not in VIEWS:
            self.fail("view", f"must be one of {', '.join(VIEWS)}, not {self.view!r}")
        if not _number(self.hfov_deg) or not 10.0 <= self.hfov_deg <= 160.0:
            self.fail("hfov_deg", f"must lie in [10, 160] degrees (a perspective view), not {self.hfov_deg!r}")
        if not _whole(self.workers) or self.workers < 1:
            self.fail("workers", f"must be a whole number of at least 1, not {self.workers!r}")

    @property
    def size(self) -> tuple[int, int]:
        """The export image size (W, H): ``image_size`` or the camera's default."""
        if self.image_size is not None:
            return (int(self.image_size[0]), int(self.image_size[1]))
        if self.view in DEFAULT_VIEW_SIZES:
            return DEFAULT_VIEW_SIZES[self.view]
        return DEFAULT_IMAGE_SIZES.get(self.camera, (160, 120))

    @property
    def rate_hz(self) -> float:
        """``rate``, which :func:`run_export_gnm` sets from the camera before it plans (4 Hz until then)."""
        return DEFAULT_MAX_RATE if self.rate is None else float(self.rate)

    @property
    def tolerance_ns(self) -> int:
        """``tolerance_s`` in ns; half a sample period by default."""
        if self.tolerance_s is None:
            return int(round(1e9 / self.rate_hz)) // 2
        return int(round(self.tolerance_s * 1e9))


def _whole(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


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
class GnmExportReport(StageReport):
    """What an export wrote. ``results``: per dataset episode, ``done`` (``value``: its :class:`EpisodeCounts`)
    or ``skipped`` (no such camera)."""

    stage: ClassVar[str] = "export_gnm"

    out: Path = field(default_factory=Path)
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
    seconds: float = 0.0

    @property
    def frames(self) -> int:
        """Images written."""
        return sum(s.length for s in self.segments)

    @property
    def n_segments(self) -> int:
        return len(self.segments)

    @property
    def per_episode(self) -> dict[str, EpisodeCounts]:
        """What sampling and cutting did to each exported episode."""
        return {r.episode_id: EpisodeCounts(**r.value) for r in self.done}

    @property
    def skipped_episodes(self) -> dict[str, str]:
        """Episode -> why it was not exported."""
        return {r.episode_id: r.reason for r in self.skipped}


def equivalent_command(dataset_root: str | Path, options: GnmExportOptions) -> str:
    """The ``huron-data export`` command line that makes the same export."""
    w, h = options.size
    parts = [
        "huron-data",
        "export",
        str(dataset_root),
        "--format",
        "gnm",
        "-o",
        str(options.out),
        "--camera",
        options.camera,
        "--rate",
        f"{options.rate_hz:g}",
        "--image-size",
        f"{w}x{h}",
        "--split",
        f"{options.split:g}",
        "--seed",
        str(options.seed),
        "--workers",
        str(options.workers),
        "--min-length",
        str(options.min_length),
        "--stop-speed",
        f"{options.stop_speed:g}",
        "--name",
        options.name,
        "--view",
        options.view,
    ]
    if options.view == "front":
        parts += ["--hfov", f"{options.hfov_deg:g}"]
    if options.tolerance_s is not None:
        parts += ["--tolerance", f"{options.tolerance_s:g}"]
    return " ".join(shlex.quote(p) for p in parts)


def camera_rate(ds: Any, camera: str) -> float:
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


def run_export_gnm(
    dataset: Any, options: GnmExportOptions, *, executor: Executor | None = None, progress: bool = True
) -> GnmExportReport:
    """Export ``dataset`` (a path or a :class:`~huron_data.Dataset`) to the visualnav-transformer layout at
    ``options.out``; see the module docstring and docs/EXPORT_GNM.md."""
    from huron_data.format.reader import Dataset

    started = time.perf_counter()
    ds = dataset if isinstance(dataset, Dataset) else Dataset(dataset)
    root = Path(ds.root)
    out = options.out
    camera = options.camera
    if not ds.episode_ids:
        raise UsageError(f"dataset {root} has no complete episode; run `huron-data convert` first")
    cams = ds.cameras()
    if camera not in cams:
        raise UsageError(
            f"dataset {root} has no camera {camera!r}; it has: {', '.join(cams) or 'none'}; "
            "set the camera option to one of them"
        )
    if out.resolve() == root.resolve() or root.resolve() in out.resolve().parents:
        raise UsageError(f"output {out} lies inside the dataset {root}; choose a directory outside it")
    if options.rate is None:
        options = replace(options, rate=camera_rate(ds, camera))
    view = resolve_view(ds, camera, options.view)
    options = replace(options, view=view)
    size = options.size

    # plan everything before touching the output: errors come before any write
    report = GnmExportReport(
        dataset=root, out=out, name=options.name, camera=camera, view=view, rate_hz=options.rate_hz, image_size=size
    )
    if view == "raw" and any(
        ds.episode_meta(e).cameras[camera].model == "dual_fisheye"
        for e in ds.episode_ids
        if camera in ds.episode_meta(e).cameras
    ):
        report.warnings.append(
            f"camera {camera!r} is dual fisheye and exported raw: the training loader's centre crop to 4:3 cuts "
            "across both lenses; view front (the default) gives one forward image"
        )
    plans: list[SegmentPlan] = []
    for eid in ds.episode_ids:
        meta_cams = ds.episode_meta(eid).cameras
        if camera not in meta_cams:
            report.results.append(
                EpisodeResult(eid, "skipped", f"no camera {camera!r} (it has: {', '.join(meta_cams) or 'none'})")
            )
            continue
        frames = ds.frames(eid, camera)
        kept, counts, arrays = plan_episode(
            frames, options.rate_hz, options.tolerance_ns, options.stop_speed, options.min_length
        )
        small_size = meta_cams[camera].small_size
        use_small = view == "raw" and small_size is not None and tuple(small_size) == tuple(size)
        if use_small and frames.num_rows and frames["small_file"].null_count:
            use_small = False
        image_view, warning = episode_view(ds, eid, camera, view, options.hfov_deg)
        if warning and kept:
            report.warnings.append(warning)
        report.views[eid] = image_view.to_json()
        plans += plan_segments(eid, kept, arrays, use_small, image_view)
        report.results.append(EpisodeResult(eid, "done", value=asdict(counts)))
        if counts.frames and not counts.segments:
            report.warnings.append(
                f"episode {eid!r}: no segment of >= {options.min_length} forward-moving samples "
                f"({counts.no_pose} targets without pose, {counts.stops} stops, {counts.backward} backward steps)"
            )
    if not plans:
        raise ProcessingError(
            f"dataset {root}: no trajectory segment of at least {options.min_length} samples at {options.rate_hz:g} Hz "
            f"with camera {camera!r}; lower min_length or stop_speed, or check that the episodes have odometry"
        )

    report.spacing_m = waypoint_spacing(plans)
    seg_eps = sorted({p.episode_id for p in plans})
    train_eps, test_eps = split_episodes(seg_eps, options.split, options.seed)
    if not test_eps and options.split < 1.0:
        report.warnings.append(
            f"only {len(seg_eps)} episode(s) with segments: the test split is empty; "
            "remove the `test:` key from the training config"
        )
    if not train_eps:
        report.warnings.append("the train split is empty (split 0); the export is for evaluation only")

    check_output(out)
    with writer_lock(out, "export_gnm", heal=False):
        _write_export(ds, out, options, plans, report, (train_eps, test_eps, seg_eps), executor, progress, started)
    report.seconds = time.perf_counter() - started
    return report


def _write_export(
    ds: Any,
    out: Path,
    options: GnmExportOptions,
    plans: list[SegmentPlan],
    report: GnmExportReport,
    episodes: tuple[list[str], list[str], list[str]],
    executor: Executor | None,
    progress: bool,
    started: float,
) -> None:
    """Write the planned export into ``out`` (the caller holds its writer lock): the marker ``incomplete``, the
    segments, the provenance and configs, the splits, and last the marker ``complete``."""
    root = Path(ds.root)
    train_eps, test_eps, seg_eps = episodes
    side = {e: "train" for e in train_eps} | {e: "test" for e in test_eps}
    camera = options.camera
    size = options.size
    previous = check_output(out)
    remove_tree(out / STAGING_DIR)  # what a killed export left (the lock says none is running)
    remove_leftover_temps(out)
    command = equivalent_command(root, options)
    marker_options = {
        "camera": camera,
        "rate_hz": options.rate_hz,
        "image_size": list(size),
        "split": options.split,
        "seed": options.seed,
        "min_length": options.min_length,
        "stop_speed": options.stop_speed,
        "tolerance_s": options.tolerance_ns / 1e9,
        "name": options.name,
        "jpeg_quality": options.quality,
        "view": options.view,
        **({"hfov_deg": options.hfov_deg} if options.view == "front" else {}),
    }
    marker: dict[str, Any] = {
        **EXPORT.stamp(),
        "export_format": "gnm",
        "status": "incomplete",
        "tool": {"name": "huron-data", "version": __version__},
        "created_ns": time.time_ns(),
        "source": {"dataset": str(root.resolve()), "episodes": ds.episode_ids},
        "options": marker_options,
        "command": command,
        "segments": sorted(set(previous.get("segments", [])) if previous else set()),
    }
    write_json_atomic(out / MARKER, marker)

    tasks = [
        Task(p.name, write_segment, (str(root), str(out), p, camera, size, options.quality), weight=len(p.frame_index))
        for p in plans
    ]
    runs = run_tasks(
        tasks,
        executor or make_executor("local", options.workers),
        desc="export gnm",
        unit="frame",
        progress=progress,
        reads=[root / MANIFEST],
        writes=[out],
    )
    with closing(runs):  # leaving the loop cancels the segments not yet written
        for outcome in runs:
            if outcome.error is not None:
                raise outcome.error
            report.copied_images += outcome.value["copied"]

    new_names = {p.name for p in plans}
    remove_stale_segments(out, new_names)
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
    write_samples(out, plans)
    write_text_atomic(out / "data_config.yaml", data_config_text(options.name, report.spacing_m))
    write_text_atomic(out / "datasets.yaml", datasets_text(options.name, out))
    report.seconds = time.perf_counter() - started
    write_text_atomic(out / "README.md", readme_text(report, root, command, len(ds.episode_ids)))
    # segment files are not fsynced one by one (3-4 ms each); one flush makes them durable
    # before the marker says complete, so a crash before this point leaves an "incomplete" export
    os.sync()
    write_splits(out, options.name, report.train, report.test)
    report.summary = {
        "segments": len(report.segments),
        "frames": report.frames,
        "episodes": len(seg_eps),
        "spacing_m": report.spacing_m,
        "copied_images": report.copied_images,
    }
    marker.update(
        status="complete",
        finished_ns=time.time_ns(),
        segments=sorted(new_names),
        splits={"train": report.train, "test": report.test, "train_episodes": train_eps, "test_episodes": test_eps},
        counts={**report.summary, "per_episode": {e: asdict(c) for e, c in report.per_episode.items()}},
        images=image_description(ds, camera, options, report),
        skipped_episodes=report.skipped_episodes,
        warnings=report.warnings,
    )
    write_json_atomic(out / MARKER, marker)
    remove_tree(out / STAGING_DIR)


def image_description(ds: Any, camera: str, options: GnmExportOptions, report: GnmExportReport) -> dict[str, Any]:
    """What the exported images are, for the marker: the camera, its model, the view (per episode) and size."""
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


__all__ = [
    "DEFAULT_IMAGE_SIZES",
    "DEFAULT_MAX_RATE",
    "DEFAULT_MIN_LENGTH",
    "GnmExportOptions",
    "GnmExportReport",
    "SegmentInfo",
    "camera_rate",
    "equivalent_command",
    "run_export_gnm",
]
