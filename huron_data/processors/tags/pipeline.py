"""The tags stage: fiducial tags found in a camera's stored images, posed, written as ``tag_detections``.

``run_tags`` is :func:`huron_data.stage.run_episode_stage` with the per-episode task
:func:`tags_episode_task`: every ``frame_step``-th image of ``options.camera`` through
:class:`~.detect.TagDetector`, each tag posed through the camera's model (:func:`~.pose.tag_pose`) and put in
the robot's frame with the episode's extrinsics. Results are recorded under ``derived.tags`` as they arrive;
episodes already processed with the same options are skipped unless ``options.force``.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pyarrow as pa

from huron_data.errors import DatasetError, UsageError
from huron_data.format.meta import TagsEpisodeResult, TagsSummary
from huron_data.format.reader import Dataset
from huron_data.format.schema import table_spec
from huron_data.geometry import matrix_to_quat
from huron_data.processors.tags.options import TagsOptions
from huron_data.runner import Executor, make_executor
from huron_data.stage import EpisodeStage, StageReport, run_options_stage, threads_per_worker

STAGE_NAME = "tags"
TABLE = "tag_detections"
BASE_FRAME = "base_link"


def _camera_geometry(ds: Dataset, episode: str, camera: str) -> Any:
    """The pixel <-> ray model of ``camera`` in ``episode``; a camera the model cannot be built for is one line."""
    from huron_data.cameras.models import CameraModelError

    meta = ds.camera_model(episode, camera)
    try:
        return meta.geometry()
    except CameraModelError as e:
        raise UsageError(
            f"episode {episode!r}: camera {camera!r} ({meta.model}) has no usable intrinsics ({e}); "
            f"convert it with its CameraInfo (--topic {camera}_info=/its/camera_info) or declare fx, fy, cx, cy "
            "in the profile's camera"
        ) from None


def tags_episode_task(root: str, episode: str, options: TagsOptions) -> TagsEpisodeResult:
    """One task of the stage: the tags of ``episode``'s images, written as its ``tag_detections``; returns the
    episode's result."""
    import cv2

    from huron_data.processors.tags.detect import TagDetector
    from huron_data.processors.tags.pose import tag_pose

    cv2.setNumThreads(max(1, options.threads or 1))
    ds = Dataset(root)
    cam = options.camera
    meta = ds.camera_model(episode, cam)
    model = _camera_geometry(ds, episode, cam)
    frames = ds.frames(episode, cam).select(["frame_index", "t_ns", "stamp_ns"]).to_pydict()
    frame_id = meta.frame_id
    try:
        T_base_cam = ds.transform(episode, BASE_FRAME, frame_id) if frame_id else None
    except DatasetError:  # no extrinsics for the camera: the base_link columns stay null
        T_base_cam = None
    detector = TagDetector(options.family, upsample=options.upsample, second_pass=options.second_pass)
    cols: dict[str, list] = {f.name: [] for f in table_spec(TABLE).fields}
    unsized: Counter[int] = Counter()
    dropped = 0
    searched = 0
    sizes_px: list[float] = []
    for k in range(0, len(frames["frame_index"]), options.frame_step):
        idx = int(frames["frame_index"][k])
        data = ds.image(episode, cam, idx)
        gray = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE)
        if gray is None:
            raise UsageError(f"episode {episode!r}: frame {idx} of {cam} does not decode as an image")
        searched += 1
        if (gray.shape[1], gray.shape[0]) != (model.width, model.height):
            model = meta.geometry(gray.shape[1], gray.shape[0])
        for det in detector.detect(gray):
            size = options.size_of(det.tag_id)
            if size is None:
                unsized[det.tag_id] += 1
                continue
            pose = tag_pose(model, det.corners, size)
            if pose is None or pose.reprojection_px > options.max_reprojection_px:
                dropped += 1
                continue
            T = pose.T_cam_tag
            q = matrix_to_quat(T[:3, :3])
            cols["t_ns"].append(int(frames["t_ns"][k]))
            cols["stamp_ns"].append(int(frames["stamp_ns"][k]))
            cols["frame_id"].append(frame_id)
            cols["tag_id"].append(det.tag_id)
            cols["confidence"].append(int(round(det.side_px)))
            for name, value in zip(("sx", "sy", "sz", "sqx", "sqy", "sqz", "sqw"), (*T[:3, 3], *q)):
                cols[name].append(float(value))
            if T_base_cam is not None:
                Tb = T_base_cam @ T
                bq = matrix_to_quat(Tb[:3, :3])
                base = (*Tb[:3, 3], *bq)
            else:
                base = (None,) * 7
            for name, value in zip(("bx", "by", "bz", "bqx", "bqy", "bqz", "bqw"), base):
                cols[name].append(None if value is None else float(value))
            cols["camera"].append(cam)
            cols["frame_index"].append(idx)
            cols["family"].append(options.family)
            cols["size_m"].append(float(size))
            cols["corners"].append([float(x) for x in det.corners.reshape(-1)])
            cols["reprojection_px"].append(pose.reprojection_px)
            cols["ambiguity"].append(pose.ambiguity)
            cols["second_pass"].append(det.second_pass)
            sizes_px.append(det.side_px)
    schema = table_spec(TABLE).arrow_schema()
    ds.write_table(TABLE, pa.table(cols, schema=schema), episode)
    reproj = cols["reprojection_px"]
    return TagsEpisodeResult(
        frames=searched,
        detections=len(cols["tag_id"]),
        frames_with_tags=len(set(cols["frame_index"])),
        tags=tuple(sorted(set(cols["tag_id"]))),
        second_pass=int(sum(cols["second_pass"])),
        unsized={str(k): v for k, v in sorted(unsized.items())},
        dropped=dropped,
        median_reprojection_px=float(np.median(reproj)) if reproj else None,
        median_side_px=float(np.median(sizes_px)) if sizes_px else None,
        base_frame=T_base_cam is not None,
    )


def dataset_summary(episodes: Mapping[str, TagsEpisodeResult]) -> TagsSummary:
    """Pooled summary over the episodes of ``derived.tags``."""
    eps = list(episodes.values())
    unsized: Counter[str] = Counter()
    for e in eps:
        unsized.update(e.unsized)
    return TagsSummary(
        episodes=len(eps),
        frames=int(sum(e.frames for e in eps)),
        detections=int(sum(e.detections for e in eps)),
        tags=tuple(sorted({t for e in eps for t in e.tags})),
        second_pass=int(sum(e.second_pass for e in eps)),
        unsized=dict(sorted(unsized.items())),
        dropped=int(sum(e.dropped for e in eps)),
    )


def _applies(ds: Dataset, episode: str, options: TagsOptions) -> str | None:
    if options.camera not in ds.cameras(episode):
        return f"no camera {options.camera!r}"
    return None


TAGS_STAGE = EpisodeStage(
    name=STAGE_NAME,
    work=tags_episode_task,
    is_done=lambda ds, eid: ds.has_table(TABLE, eid),
    summarize=dataset_summary,
    applies=_applies,
    weight=lambda ds, eid: float(max(1, sum(ds.episode_meta(eid).counts.frames.values()))),
    result_type=TagsEpisodeResult,
    summary_type=TagsSummary,
)


@dataclass
class TagsReport(StageReport[TagsSummary]):
    """Per episode ``done`` / ``skipped`` / ``failed``, each ``value`` that episode's result; ``summary`` the
    pooled one recorded under ``derived.tags``; ``warnings`` e.g. the tags found without a size."""

    stage: ClassVar[str] = STAGE_NAME

    summary: TagsSummary = field(default_factory=TagsSummary)

    @property
    def episodes(self) -> dict[str, TagsEpisodeResult]:
        """Episode id -> its result, for the episodes done or skipped as already processed in this run."""
        return {r.episode_id: r.value for r in self.results if isinstance(r.value, TagsEpisodeResult)}

    def lines(self) -> list[str]:
        s = self.summary
        tags = ", ".join(str(t) for t in s.tags) or "none"
        return [f"episodes {s.episodes}  frames {s.frames}  detections {s.detections}  tags {tags}"]


def run_tags(
    dataset: Dataset | str | Path,
    options: TagsOptions,
    *,
    executor: Executor | None = None,
    progress: bool = True,
) -> TagsReport:
    """Tags of ``options.family`` in the images of ``options.camera`` of every complete episode (or
    ``options.episodes``), written as each episode's ``tag_detections``.

    Stops before any work with one line when no chosen episode has the camera, or when the camera has no
    model to pose tags with (a pinhole without intrinsics). Runs on ``executor`` (default: ``options.workers``
    local processes with ``options.threads`` OpenCV threads each).
    """
    ds = dataset if isinstance(dataset, Dataset) else Dataset(dataset)
    report = TagsReport(ds.root)
    chosen = [e for e in (options.episodes or ds.episode_ids) if e in ds.episode_ids]
    with_camera = [e for e in chosen if options.camera in ds.cameras(e)]
    if chosen and not with_camera:
        cams = sorted({c for e in chosen for c in ds.cameras(e)})
        raise UsageError(
            f"no episode of {ds.root} has camera {options.camera!r}; its cameras: {', '.join(cams) or 'none'}"
        )
    for e in with_camera:
        _camera_geometry(ds, e, options.camera)
    executor = executor or make_executor("local", options.workers)
    if options.threads is None:
        options = replace(options, threads=threads_per_worker(executor))
    run_options_stage(TAGS_STAGE, ds, options, report, executor=executor, progress=progress)
    unsized = report.summary.unsized
    if unsized:
        ids = ", ".join(f"{k} ({v}x)" for k, v in unsized.items())
        report.warnings.append(
            f"tags without a size were found and not written: {ids}; give --tag-size METRES or ID=METRES"
        )
    return report


__all__ = ["TAGS_STAGE", "TagsReport", "run_tags", "tags_episode_task"]
