"""Planning a GNM export (pure, no writes): sample each episode by time, cut it into forward-moving segments,
split the episodes into train and test.

Samples are taken by time at ``rate`` Hz: a grid of target times from the first
frame, each filled by the nearest camera frame within a tolerance (half a period
by default). Position and yaw are that frame's odometry pose from the frames
table. A segment ends where a target has no frame, the frame has no pose, the
robot moves slower than ``stop_speed`` over the sample interval, or the
displacement projected on the heading is negative (their loader assumes forward
motion); segments shorter than ``min_length`` are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa
from numpy.typing import ArrayLike

from huron_data.exports.gnm.view import ImageView


@dataclass
class EpisodeCounts:
    """What sampling and cutting did to one episode (numbers of target times / steps)."""

    frames: int = 0  # camera frames in the episode
    targets: int = 0  # sample times on the rate grid
    no_frame: int = 0  # targets with no frame within the tolerance
    no_pose: int = 0  # targets whose frame has no odometry pose
    stops: int = 0  # steps slower than stop_speed
    backward: int = 0  # steps with negative displacement along the heading
    segments: int = 0  # segments kept
    short_segments: int = 0  # segments dropped as shorter than min_length
    samples: int = 0  # samples exported (images)


@dataclass
class SegmentPlan:
    """The samples of one segment, ready to be written."""

    name: str
    episode_id: str
    frame_index: np.ndarray  # int64 [T], rows of the camera's frames (frame_index column)
    t_ns: np.ndarray  # int64 [T]
    position: np.ndarray  # float64 [T, 2]
    yaw: np.ndarray  # float64 [T]
    use_small: bool  # copy the dataset's training-size JPEGs (they have the export size)
    view: ImageView = ImageView("raw")  # what of the frame each image is (a 360 camera's forward view)

    @property
    def distance_m(self) -> float:
        """Path length over the samples."""
        return float(np.hypot(*np.diff(self.position, axis=0).T).sum()) if len(self.position) > 1 else 0.0


def sample_by_time(t_ns: ArrayLike, rate_hz: float, tolerance_ns: int) -> tuple[np.ndarray, np.ndarray]:
    """Target times every ``1/rate`` s from the first frame, and the nearest frame of each.

    ``t_ns`` must be sorted. Returns (targets int64 [K], frame row int64 [K], -1 where no
    frame lies within ``tolerance_ns``). A frame fills at most one target: when two
    targets pick the same frame the later one gets -1.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    if len(t) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    period = int(round(1e9 / rate_hz))
    targets = t[0] + np.arange((t[-1] - t[0]) // period + 1, dtype=np.int64) * period
    hi = np.clip(np.searchsorted(t, targets), 0, len(t) - 1)
    lo = np.clip(hi - 1, 0, len(t) - 1)
    nearest = np.where(np.abs(t[hi] - targets) < np.abs(t[lo] - targets), hi, lo)
    rows = np.where(np.abs(t[nearest] - targets) <= tolerance_ns, nearest, -1).astype(np.int64)
    dup = np.zeros(len(rows), dtype=bool)
    dup[1:] = (rows[1:] == rows[:-1]) & (rows[1:] >= 0)
    rows[dup] = -1
    return targets, rows


def motion_steps(
    t_ns: ArrayLike, x: ArrayLike, y: ArrayLike, yaw: ArrayLike, stop_speed: float
) -> tuple[np.ndarray, np.ndarray]:
    """Per step k-1 -> k (length K-1): (stopped, backward).

    ``stopped``: distance / time below ``stop_speed``; ``backward``: displacement
    projected on the heading at k-1 below zero.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    xs, ys, yaws = (np.asarray(a, dtype=float) for a in (x, y, yaw))
    dx, dy = np.diff(xs), np.diff(ys)
    dt = np.diff(t) * 1e-9
    with np.errstate(invalid="ignore", divide="ignore"):
        speed = np.hypot(dx, dy) / dt
    stopped = ~(speed >= stop_speed)
    forward = np.cos(yaws[:-1]) * dx + np.sin(yaws[:-1]) * dy
    backward = forward < 0
    return stopped, backward


SortedFrames = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
"""(t_ns, frame_index, x, y, yaw) of a frames table sorted by time."""


def plan_episode(
    frames: pa.Table, rate_hz: float, tolerance_ns: int, stop_speed: float, min_length: int
) -> tuple[list[np.ndarray], EpisodeCounts, SortedFrames]:
    """Segments of one camera's frames table: ([row indices into the sorted frames, ...], counts, sorted arrays)."""
    counts = EpisodeCounts(frames=frames.num_rows)
    t_all = frames["t_ns"].to_numpy()
    order = np.argsort(t_all, kind="stable")
    t = t_all[order]
    fidx = frames["frame_index"].to_numpy().astype(np.int64)[order]
    x = frames["x"].to_numpy(zero_copy_only=False)[order].astype(float)
    y = frames["y"].to_numpy(zero_copy_only=False)[order].astype(float)
    yaw = frames["yaw"].to_numpy(zero_copy_only=False)[order].astype(float)
    has_pose = np.isfinite(x) & np.isfinite(y) & np.isfinite(yaw)
    targets, rows = sample_by_time(t, rate_hz, tolerance_ns)
    counts.targets = len(targets)
    have_frame = rows >= 0
    counts.no_frame = int((~have_frame).sum())
    ok = have_frame.copy()
    ok[have_frame] = has_pose[rows[have_frame]]
    counts.no_pose = int((have_frame & ~ok).sum())

    # step k-1 -> k joins two samples of one segment when both exist and the robot moved forward
    r = np.where(ok, rows, 0)
    stopped, backward = motion_steps(t[r], x[r], y[r], yaw[r], stop_speed)
    both = ok[:-1] & ok[1:]
    counts.stops = int((both & stopped).sum())
    counts.backward = int((both & backward & ~stopped).sum())
    joined = both & ~stopped & ~backward
    segments: list[list[int]] = []
    start = None
    for k in range(len(rows)):
        if not ok[k]:
            start = None
            continue
        if start is None or not joined[k - 1]:
            segments.append([k])
            start = k
        else:
            segments[-1].append(k)
    kept = []
    for seg in segments:
        if len(seg) >= min_length:
            kept.append(rows[np.asarray(seg)])
        else:
            counts.short_segments += 1
    counts.segments = len(kept)
    counts.samples = int(sum(len(s) for s in kept))
    return kept, counts, (t, fidx, x, y, yaw)


def plan_segments(
    eid: str, kept: list[np.ndarray], arrays: SortedFrames, use_small: bool, view: ImageView | None = None
) -> list[SegmentPlan]:
    """The :class:`SegmentPlan` of each kept segment of episode ``eid`` (named ``<eid>_<k>``)."""
    t, fidx, x, y, yaw = arrays
    return [
        SegmentPlan(
            name=f"{eid}_{k}",
            episode_id=eid,
            frame_index=fidx[rows],
            t_ns=t[rows],
            position=np.stack([x[rows], y[rows]], axis=1),
            yaw=yaw[rows],
            use_small=use_small,
            view=view or ImageView("raw"),
        )
        for k, rows in enumerate(kept)
    ]


def waypoint_spacing(plans: list[SegmentPlan]) -> float:
    """The mean distance between consecutive samples over all segments (their ``metric_waypoint_spacing``)."""
    steps = [np.hypot(*np.diff(p.position, axis=0).T) for p in plans if len(p.position) > 1]
    flat = np.concatenate(steps) if steps else np.zeros(0)
    return float(flat.mean()) if len(flat) else 0.0


def split_episodes(episodes: list[str], split: float, seed: int) -> tuple[list[str], list[str]]:
    """Seeded shuffle of the (sorted) episodes, the first ``round(split * n)`` for training.

    With two or more episodes and 0 < split < 1 both sides get at least one episode.
    """
    eps = sorted(episodes)
    order = [eps[i] for i in np.random.default_rng(seed).permutation(len(eps))]
    n = len(order)
    n_train = int(round(split * n))
    if n >= 2 and 0.0 < split < 1.0:
        n_train = min(max(n_train, 1), n - 1)
    return order[:n_train], order[n_train:]
