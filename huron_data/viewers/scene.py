"""What the viewers show of one episode, read from a dataset once and shared by Rerun and Foxglove.

:class:`EpisodeScene` cuts an episode's tables to a time window (``start_s`` /
``end_s`` seconds from the episode start) and gives each stream as NumPy arrays
in the frames the viewers draw in: robot poses and pedestrian tracks in
``odom``, LiDAR points and AR detections in ``base_link``, camera boxes in image
pixels. Tables are read once (they are small next to the images); images are
never decoded: viewers read each frame's JPEG bytes with :meth:`image` as they
log it, so memory does not grow with the episode.

::

    scene = EpisodeScene(ds, "episode_000", start_s=10, end_s=40, chain=3)
    for lo, hi in scene.windows(5.0):
        rows = scene.odometry.rows(lo, hi)          # slice of the odometry arrays
        pts, lengths = scene.scan_points(rows_of_scan)

Nothing here imports a viewer library; the viewers (:mod:`huron_data.viewers.rerun`,
:mod:`huron_data.exports.foxglove`) turn these arrays into their messages.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from huron_data.cameras.models import CameraModel, CameraModelError
from huron_data.errors import DatasetError, UsageError
from huron_data.format.reader import Dataset
from huron_data.geometry import (
    se2_compose,
    se2_inverse,
    se2_to_se3,
    unflatten_se3,
    velocities_from_poses,
    yaw_to_quat,
)
from huron_data.viewers.panorama import (
    PANORAMA_MODELS,
    boxes_to_panorama,
    panorama_size,
    render_panorama,
    split_at_seam,
)

ODOM_FRAME = "odom"
LASER_FRAMES = ("laser", "base_laser", "laser_link", "base_scan")  # the frame of the scan, first one known wins
TRAIL_STEP_S = 0.2  # pedestrian trails keep one point per this many seconds
INTERACTION_DISTANCE_M = 2.0  # the pedestrians stage's default, used when the manifest does not say
PALETTE: tuple[tuple[int, int, int], ...] = (  # matplotlib tab20: stable, distinct track colours
    (31, 119, 180),
    (174, 199, 232),
    (255, 127, 14),
    (255, 187, 120),
    (44, 160, 44),
    (152, 223, 138),
    (214, 39, 40),
    (255, 152, 150),
    (148, 103, 189),
    (197, 176, 213),
    (140, 86, 75),
    (196, 156, 148),
    (227, 119, 194),
    (247, 182, 210),
    (127, 127, 127),
    (199, 199, 199),
    (188, 189, 34),
    (219, 219, 141),
    (23, 190, 207),
    (158, 218, 229),
)
INTERACTION_COLOR = (230, 20, 60)


def track_color(track_id: int) -> tuple[int, int, int]:
    """The colour of a pedestrian track: the same id gets the same colour in every viewer and run."""
    return PALETTE[(int(track_id) * 7) % len(PALETTE)]


@dataclass
class Stream:
    """A time-sorted stream: ``t_ns`` (int64) and named columns (NumPy arrays of the same length)."""

    t_ns: np.ndarray
    columns: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t_ns)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def rows(self, lo_ns: int, hi_ns: int) -> slice:
        """The rows with ``lo_ns <= t_ns < hi_ns``."""
        a, b = np.searchsorted(self.t_ns, [lo_ns, hi_ns], side="left")
        return slice(int(a), int(b))


@dataclass(frozen=True)
class SensorFrame:
    """A static frame below the base frame: ``path`` from the base (``("fisheye_link", "fisheye_optical")``),
    T_parent_child as ``xyz`` and ``quat`` (x, y, z, w)."""

    parent: str
    child: str
    path: tuple[str, ...]
    xyz: tuple[float, float, float]
    quat: tuple[float, float, float, float]


@dataclass
class Track:
    """One pedestrian track in the window: time-sorted positions in ``odom``, distance to the robot, and whether
    each instant counts as an interaction (within the interaction distance)."""

    track_id: int
    t_ns: np.ndarray
    xy: np.ndarray
    distance: np.ndarray
    close: np.ndarray
    trail_start: np.ndarray  # per row: the first row of its trail
    trail_stride: int  # rows between trail points (about TRAIL_STEP_S)

    @property
    def end_ns(self) -> int:
        return int(self.t_ns[-1])

    def trail_rows(self, k: int) -> range:
        """The rows of the trail that ends at row ``k``, oldest first, ``k`` included."""
        a = int(self.trail_start[k])
        return range(k - ((k - a) // self.trail_stride) * self.trail_stride, k + 1, self.trail_stride)


@dataclass
class Boxes:
    """Camera boxes of one frame: ``xyxy`` [N, 4] in pixels of the logged image size, ``track_ids`` (-1: none)."""

    xyxy: np.ndarray
    track_ids: np.ndarray
    scores: np.ndarray


@dataclass
class ChainView:
    """A chained pair drawn in the viewed episode's odom frame.

    ``current_path`` / ``goal_path`` are both episodes' odometry (x, y, yaw) mapped through the match; the
    current frame's pose, the subgoal pose ``current . T_gt`` and the tag position are in the same frame.
    """

    pair_id: int
    tag_id: int
    current_episode_id: str
    goal_episode_id: str
    current_path: np.ndarray
    goal_path: np.ndarray
    current_pose: np.ndarray
    current_t_ns: int
    subgoal_pose: np.ndarray
    goal_t_ns: int
    tag_xy: np.ndarray
    T_gt: np.ndarray  # (x, y, yaw) of the subgoal in the current robot frame


def _numpy(table: pa.Table, name: str, dtype: Any = None) -> np.ndarray:
    col = table[name].combine_chunks() if table.num_rows else pa.array([], table.schema.field(name).type)
    arr = col.to_numpy(zero_copy_only=False)
    return arr.astype(dtype) if dtype is not None else arr


def _sorted(table: pa.Table) -> pa.Table:
    if table.num_rows < 2:
        return table
    t_ns = _numpy(table, "t_ns", np.int64)
    if np.all(t_ns[1:] >= t_ns[:-1]):
        return table  # as written: a take would copy every column (the scans' ranges) for nothing
    return table.take(pa.array(np.argsort(t_ns, kind="stable")))


class EpisodeScene:
    """One episode of a dataset, cut to ``[start_s, end_s)`` seconds from its start, as the viewers draw it.

    ``chain`` is a ``pair_id`` of ``derived/chain_pairs`` whose two trajectories and subgoal are drawn too
    (the viewed episode must be one of the pair's). ``size`` is ``full`` or ``small`` (the training-size
    copies); camera boxes are scaled to it. ``panorama``: each dual-fisheye camera is also given as a 2:1
    panorama (:meth:`panorama_image`, :meth:`panorama_boxes`; :mod:`huron_data.viewers.panorama`).
    """

    def __init__(
        self,
        ds: Dataset,
        episode: str,
        *,
        start_s: float | None = None,
        end_s: float | None = None,
        chain: int | None = None,
        size: str = "full",
        trail_s: float = 2.0,
        panorama: bool = False,
    ):
        self.ds = ds
        self.episode = episode
        self.meta = ds.episode_meta(episode)
        self.size = size
        self.panorama = bool(panorama)
        self.trail_ns = int(round(trail_s * 1e9))
        duration = self.meta.duration_s
        if start_s is not None and start_s >= duration:
            raise UsageError(
                f"episode {episode!r} lasts {duration:.1f} s: start_s {start_s:g} lies past its end; "
                f"choose a start below {duration:.1f}"
            )
        self.lo_ns = self.meta.start_ns + (int(round(start_s * 1e9)) if start_s is not None else 0)
        self.hi_ns = self.meta.start_ns + int(round(end_s * 1e9)) + 1 if end_s is not None else self.meta.end_ns + 1
        self.warnings: list[str] = []
        # a bad chain id is a usage error before anything is logged
        self.chain: ChainView | None = chain_view(ds, chain, episode) if chain is not None else None

    # ------------------------------------------------------------------ reading
    def _table(self, name: str, columns: list[str] | None = None) -> pa.Table:
        t = self.ds.table(name, self.episode, columns=columns)
        if t.num_rows and "t_ns" in t.column_names:
            lo, hi = pc.min_max(t["t_ns"]).values()
            if lo.as_py() < self.lo_ns or hi.as_py() >= self.hi_ns:  # else the whole table is in the window
                t = t.filter(pc.and_(pc.greater_equal(t["t_ns"], self.lo_ns), pc.less(t["t_ns"], self.hi_ns)))
        return _sorted(t)

    def has(self, name: str) -> bool:
        """Whether the episode has processor table ``name`` (``pedestrians``, ``detections``, ``graph_nodes``)."""
        return self.ds.has_table(name, self.episode)

    def windows(self, step_s: float) -> Iterator[tuple[int, int]]:
        """Consecutive ``[lo, hi)`` windows of ``step_s`` seconds covering the scene."""
        step = max(1, int(round(step_s * 1e9)))
        lo = self.lo_ns
        while lo < self.hi_ns:
            yield lo, min(lo + step, self.hi_ns)
            lo += step

    @property
    def cameras(self) -> list[str]:
        return list(self.meta.cameras)

    # ------------------------------------------------------------------ robot
    @cached_property
    def odometry(self) -> Stream:
        """Robot poses T_odom_base: ``x``, ``y``, ``z``, ``yaw``, ``quat`` [N, 4]; ``v``, ``omega`` from the poses."""
        t = self._table("odometry", ["t_ns", "x", "y", "z", "yaw"])
        ts = _numpy(t, "t_ns", np.int64)
        x, y, z, yaw = (_numpy(t, c, np.float64) for c in ("x", "y", "z", "yaw"))
        v, omega = velocities_from_poses(ts, x, y, yaw)
        return Stream(ts, {"x": x, "y": y, "z": z, "yaw": yaw, "quat": yaw_to_quat(yaw), "v": v, "omega": omega})

    @cached_property
    def sensor_frames(self) -> list[SensorFrame]:
        """The extrinsics below the base frame, parents before children (edges not connected to it are left out)."""
        ext = self.meta.extrinsics
        children: dict[str, list[dict[str, Any]]] = {}
        for e in ext.edges:
            children.setdefault(str(e["parent"]).lstrip("/"), []).append(e)
        out: list[SensorFrame] = []
        queue: list[tuple[str, tuple[str, ...]]] = [(ext.base_frame, ())]
        seen = {ext.base_frame}
        while queue:
            frame, path = queue.pop(0)
            for e in children.get(frame, []):
                child = str(e["child"]).lstrip("/")
                if child in seen:
                    continue
                seen.add(child)
                x, y, z = (float(v) for v in e["xyz"])
                qx, qy, qz, qw = (float(v) for v in (e.get("quat") or [0.0, 0.0, 0.0, 1.0]))
                out.append(SensorFrame(frame, child, (*path, child), (x, y, z), (qx, qy, qz, qw)))
                queue.append((child, (*path, child)))
        return out

    @property
    def base_frame(self) -> str:
        return self.meta.extrinsics.base_frame

    # ------------------------------------------------------------------ LiDAR
    @cached_property
    def laser_frame(self) -> str | None:
        """The scan's frame among the extrinsics (None: none known; points are then taken as in the base frame)."""
        names = {f.child for f in self.sensor_frames}
        return next((f for f in LASER_FRAMES if f in names), None)

    @cached_property
    def T_base_laser(self) -> np.ndarray:
        if self.laser_frame is None:
            if len(self.scan):
                self.warnings.append(
                    f"episode {self.episode!r}: no extrinsics for the LiDAR (frames "
                    f"{', '.join(LASER_FRAMES)}); scan points drawn as if in {self.base_frame}"
                )
            return np.eye(4)
        return self.ds.transform(self.episode, self.base_frame, self.laser_frame)

    @cached_property
    def scan(self) -> Stream:
        """Scans: ``ranges`` [S, B] float32, ``angle_min``, ``angle_increment``, ``range_min``, ``range_max``."""
        t = self._table("scan")
        cols: dict[str, np.ndarray] = {
            c: _numpy(t, c, np.float32)
            for c in ("angle_min", "angle_increment", "range_min", "range_max", "time_increment")
        }
        if t.num_rows:
            flat = t["ranges"].combine_chunks().flatten().to_numpy(zero_copy_only=False).astype(np.float32, copy=False)
            cols["ranges"] = flat.reshape(t.num_rows, -1)
        else:
            cols["ranges"] = np.zeros((0, 0), np.float32)
        return Stream(_numpy(t, "t_ns", np.int64), cols)

    def scan_points(self, rows: slice) -> tuple[np.ndarray, np.ndarray]:
        """Valid beams of scans ``rows`` as points in the base frame: (float32 [P, 3], points per scan [S])."""
        s = self.scan
        r = s["ranges"][rows]
        if not len(r):
            return np.zeros((0, 3), np.float32), np.zeros(0, np.int64)
        beams = np.arange(r.shape[1], dtype=np.float64)
        ang = s["angle_min"][rows, None].astype(np.float64) + beams[None, :] * s["angle_increment"][rows, None]
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(r) & (r >= s["range_min"][rows, None]) & (r <= s["range_max"][rows, None])
        rr_ = r[ok].astype(np.float64)
        pts = np.stack([rr_ * np.cos(ang[ok]), rr_ * np.sin(ang[ok]), np.zeros_like(rr_), np.ones_like(rr_)])
        T = self.T_base_laser
        return (T[:3] @ pts).T.astype(np.float32), ok.sum(axis=1).astype(np.int64)

    # ------------------------------------------------------------------ bumper
    @cached_property
    def bumper(self) -> Stream:
        t = self._table("bumper", ["t_ns", "left", "right"])
        return Stream(_numpy(t, "t_ns", np.int64), {"left": _numpy(t, "left", bool), "right": _numpy(t, "right", bool)})

    # ------------------------------------------------------------------ cameras
    def frames(self, camera: str) -> Stream:
        """Camera frames in the window: ``frame_index`` and the image bytes length."""
        cache = self.__dict__.setdefault("_frames", {})
        if camera not in cache:
            f = self.ds.frames(self.episode, camera)
            f = f.filter(pc.and_(pc.greater_equal(f["t_ns"], self.lo_ns), pc.less(f["t_ns"], self.hi_ns)))
            f = _sorted(f)
            length = "small_length" if self.size == "small" else "image_length"
            cache[camera] = Stream(
                _numpy(f, "t_ns", np.int64),
                {"frame_index": _numpy(f, "frame_index", np.int64), "length": _numpy(f, length, np.int64)},
            )
        return cache[camera]

    def image_wh(self, camera: str) -> tuple[int, int]:
        """(W, H) of the logged images of ``camera``."""
        cam = self.meta.cameras[camera]
        if self.size == "small":
            if cam.small_size is None:
                raise UsageError(
                    f"episode {self.episode!r} camera {camera!r} has no training-size copies; "
                    "view the full-size images or convert with --image-size"
                )
            return cam.small_size
        return cam.width, cam.height

    def image(self, camera: str, frame_index: int) -> bytes:
        """The encoded (JPEG) bytes of one frame, as stored: no decode, no re-encode."""
        return self.ds.image(self.episode, camera, int(frame_index), size=self.size)

    def boxes(self, camera: str) -> dict[int, Boxes]:
        """Camera boxes per frame index: the ``detections`` rows of this camera (the pedestrians' boxes when the
        episode has no detections table), scaled to the logged image size. Boxes are in the pixels of the stored
        image, whatever the model (a dual-fisheye camera's: the raw two-lens image); only an equirectangular
        camera's boxes that run past its seam are cut there into two pieces (:func:`split_at_seam`)."""
        cache = self.__dict__.setdefault("_boxes", {})
        if camera in cache:
            return cache[camera]
        cols = ["t_ns", "frame_index", "box_u0", "box_v0", "box_u1", "box_v1", "track_id"]
        if self.has("detections"):
            t = self._table("detections", [*cols, "sensor", "score"])
            t = t.filter(pc.and_(pc.equal(t["sensor"], camera), pc.is_valid(t["box_u0"])))
        elif self.has("pedestrians") and self._detection_camera() == camera:
            t = self._table("pedestrians", cols)
            t = t.filter(pc.is_valid(t["box_u0"]))
            t = t.append_column("score", pa.array(np.ones(t.num_rows, np.float32)))
        else:
            t = None
        out: dict[int, Boxes] = {}
        if t is not None and t.num_rows:
            fidx = _numpy(t, "frame_index", np.int64)
            xyxy = np.stack([_numpy(t, c, np.float64) for c in ("box_u0", "box_v0", "box_u1", "box_v1")], axis=1)
            cam = self.meta.cameras[camera]
            w, h = self.image_wh(camera)
            xyxy *= np.array([w / cam.width, h / cam.height, w / cam.width, h / cam.height])
            tid = t["track_id"].fill_null(-1).to_numpy(zero_copy_only=False).astype(np.int64)
            score = _numpy(t, "score", np.float64)
            if cam.model == "equirectangular":  # boxes across the seam (u0 < 0 or u1 > W): two pieces in the image
                xyxy, piece_of = split_at_seam(xyxy, w)
                fidx, tid, score = fidx[piece_of], tid[piece_of], score[piece_of]
            order = np.argsort(fidx, kind="stable")
            fidx, xyxy, tid, score = fidx[order], xyxy[order], tid[order], score[order]
            starts = np.flatnonzero(np.r_[True, fidx[1:] != fidx[:-1]])
            for a, b in zip(starts, np.r_[starts[1:], len(fidx)]):
                out[int(fidx[a])] = Boxes(xyxy[a:b], tid[a:b], score[a:b])
        cache[camera] = out
        return out

    def camera_model(self, camera: str) -> CameraModel:
        """The pixel <-> ray model of ``camera`` at the logged image size (full or the training-size copy)."""
        cache = self.__dict__.setdefault("_models", {})
        if camera not in cache:
            try:
                cache[camera] = self.meta.cameras[camera].geometry(*self.image_wh(camera))
            except CameraModelError as err:
                raise UsageError(
                    f"episode {self.episode!r} camera {camera!r}: its model cannot be built ({err}); "
                    "run `huron-data validate` and re-convert with a fixed profile"
                ) from err
        return cache[camera]

    @property
    def panorama_cameras(self) -> list[str]:
        """The cameras given as a panorama too: with ``panorama``, each dual-fisheye camera with frames."""
        if not self.panorama:
            return []
        return [c for c in self.cameras if self.meta.cameras[c].model in PANORAMA_MODELS and len(self.frames(c))]

    def panorama_wh(self, camera: str) -> tuple[int, int]:
        """(W, H) of the panorama of ``camera``: 2 H x H, H the logged image height."""
        return panorama_size(self.camera_model(camera))

    def panorama_image(self, camera: str, frame_index: int) -> bytes:
        """One frame of ``camera`` reprojected to a 2:1 equirectangular panorama (JPEG bytes)."""
        data = self.image(camera, frame_index)
        try:
            return render_panorama(data, self.camera_model(camera))
        except ValueError as err:
            raise DatasetError(
                f"episode {self.episode!r} camera {camera!r} frame {frame_index}: no panorama ({err}); "
                "run `huron-data validate` on the dataset"
            ) from err

    def panorama_boxes(self, camera: str) -> dict[int, Boxes]:
        """:meth:`boxes` of ``camera`` mapped through its model into its panorama (a box across the panorama's
        seam is two pieces with the same track id)."""
        cache = self.__dict__.setdefault("_pano_boxes", {})
        if camera not in cache:
            model = self.camera_model(camera)
            out: dict[int, Boxes] = {}
            for idx, b in self.boxes(camera).items():
                pieces, src = boxes_to_panorama(b.xyxy, model)
                if len(src):
                    out[idx] = Boxes(pieces, b.track_ids[src], b.scores[src])
            cache[camera] = out
        return cache[camera]

    def _detection_camera(self) -> str | None:
        entry = self.ds.manifest.derived.get("pedestrians")
        cam = entry.options.get("camera") if entry is not None else None
        return cam if cam in self.meta.cameras else None

    # ------------------------------------------------------------------ pedestrians
    @property
    def interaction_distance_m(self) -> float:
        entry = self.ds.manifest.derived.get("pedestrians")
        value = entry.options.get("interaction_distance_m") if entry is not None else None
        return float(value) if isinstance(value, (int, float)) else INTERACTION_DISTANCE_M

    @cached_property
    def tracks(self) -> list[Track]:
        """Pedestrian tracks in the window (none when the pedestrians stage has not run on the episode)."""
        if not self.has("pedestrians"):
            return []
        t = self._table("pedestrians", ["track_id", "t_ns", "x", "y", "distance"])
        if not t.num_rows:
            return []
        tid = _numpy(t, "track_id", np.int64)
        ts = _numpy(t, "t_ns", np.int64)
        x, y, d = _numpy(t, "x", float), _numpy(t, "y", float), _numpy(t, "distance", float)
        near = self.interaction_distance_m
        # one stable sort by track keeps each track's rows in time order: the tracks are slices of it, not a
        # boolean mask over all rows per track (hundreds of tracks in a crowded episode)
        order = np.argsort(tid, kind="stable")
        tid, ts, d = tid[order], ts[order], d[order]
        xy = np.stack([x[order], y[order]], axis=1)
        cuts = np.flatnonzero(tid[1:] != tid[:-1]) + 1
        out = []
        for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(tid)]):
            tk = ts[a:b]
            dt = np.median(np.diff(tk)) if len(tk) > 1 else TRAIL_STEP_S * 1e9
            stride = max(1, int(round(TRAIL_STEP_S * 1e9 / max(dt, 1.0))))
            start = np.searchsorted(tk, tk - self.trail_ns, side="left")
            out.append(Track(int(tid[a]), tk, xy[a:b], d[a:b], d[a:b] <= near, start, stride))
        return out

    @cached_property
    def nearest_pedestrian(self) -> Stream:
        """Per tracked instant, the distance of the nearest pedestrian to the robot (m)."""
        if not self.tracks:
            return Stream(np.zeros(0, np.int64), {"distance": np.zeros(0)})
        ts = np.concatenate([tr.t_ns for tr in self.tracks])
        d = np.concatenate([tr.distance for tr in self.tracks])
        order = np.lexsort((d, ts))
        ts, d = ts[order], d[order]
        first = np.r_[True, ts[1:] != ts[:-1]]
        return Stream(ts[first], {"distance": d[first]})

    def trail(self, track: Track, k: int) -> np.ndarray:
        """Positions of ``track`` in the ``trail_s`` seconds up to its row ``k`` (oldest first), [M, 2]: about one
        per :data:`TRAIL_STEP_S`, ending at row ``k``."""
        rows = track.trail_rows(k)
        return track.xy[rows.start : rows.stop : rows.step]

    # ------------------------------------------------------------------ AR tags
    @cached_property
    def ar_detections(self) -> Stream:
        """AR detections with a base-frame pose: ``tag_id``, ``xyz`` [N, 3], ``quat`` [N, 4] (T_base_tag)."""
        t = self._table("ar_detections", ["t_ns", "tag_id", "bx", "by", "bz", "bqx", "bqy", "bqz", "bqw"])
        if t.num_rows:
            t = t.filter(pc.is_valid(t["bx"]))
        return Stream(
            _numpy(t, "t_ns", np.int64),
            {
                "tag_id": _numpy(t, "tag_id", np.int64),
                "xyz": np.stack([_numpy(t, c, float) for c in ("bx", "by", "bz")], axis=1).reshape(-1, 3),
                "quat": np.stack([_numpy(t, c, float) for c in ("bqx", "bqy", "bqz", "bqw")], axis=1).reshape(-1, 4),
            },
        )

    @cached_property
    def ar_groups(self) -> list[tuple[int, slice]]:
        """(t_ns, rows) per AlvarMarkers message in the window."""
        ts = self.ar_detections.t_ns
        if not len(ts):
            return []
        starts = np.flatnonzero(np.r_[True, ts[1:] != ts[:-1]])
        ends = np.r_[starts[1:], len(ts)]
        return [(int(ts[a]), slice(int(a), int(b))) for a, b in zip(starts, ends)]

    def ar_groups_in(self, lo_ns: int, hi_ns: int) -> list[tuple[int, slice]]:
        """The AlvarMarkers messages with ``lo_ns <= t_ns < hi_ns``."""
        times = self.__dict__.get("_ar_times")
        if times is None:
            times = self.__dict__["_ar_times"] = np.array([t for t, _ in self.ar_groups], dtype=np.int64)
        a, b = np.searchsorted(times, [lo_ns, hi_ns], side="left")
        return self.ar_groups[int(a) : int(b)]

    @cached_property
    def anchors(self) -> list[dict[str, Any]]:
        """The chain stage's anchors of this episode: ``tag_id``, ``pass_index``, ``T_odom_tag`` (4x4), ``t_ns``."""
        try:
            t = self.ds.derived_table("chain_anchors")
        except DatasetError:
            return []
        t = t.filter(pc.equal(t["episode_id"], self.episode))
        out = []
        for row in t.to_pylist():
            T_odom_base = se2_to_se3(np.array([row["odom_x"], row["odom_y"], row["odom_yaw"]]))
            out.append(
                {
                    "tag_id": int(row["tag_id"]),
                    "pass_index": int(row["pass_index"]),
                    "t_ns": int(row["t_ns"]),
                    "T_odom_tag": T_odom_base @ unflatten_se3(np.asarray(row["T_base_tag"])),
                }
            )
        return out

    # ------------------------------------------------------------------ graph
    @cached_property
    def graph(self) -> dict[str, np.ndarray] | None:
        """The topological graph of the episode: node ``xy`` [N, 2] (rows with a pose), ``node`` ids, ``edges``
        [E, 2] of node ids; None when the graph stage has not run."""
        if not self.has("graph_nodes"):
            return None
        nodes = self.ds.table("graph_nodes", self.episode)
        nodes = nodes.filter(pc.is_valid(nodes["x"]))
        ids = _numpy(nodes, "node", np.int64)
        xy = np.stack([_numpy(nodes, "x", float), _numpy(nodes, "y", float)], axis=1).reshape(-1, 2)
        edges = self.ds.table("graph_edges", self.episode) if self.has("graph_edges") else None
        e = (
            np.stack([_numpy(edges, "source", np.int64), _numpy(edges, "target", np.int64)], axis=1)
            if edges is not None and edges.num_rows
            else np.zeros((0, 2), np.int64)
        )
        known = set(ids.tolist())
        e = e[[a in known and b in known for a, b in e.tolist()]] if len(e) else e
        return {"node": ids, "xy": xy, "edges": e.reshape(-1, 2)}


def chain_pair(ds: Dataset, chain_id: int) -> dict[str, Any]:
    """Row ``chain_id`` of ``derived/chain_pairs``, or one clear error when there is none."""
    try:
        pairs = ds.derived_table("chain_pairs")
    except DatasetError as err:
        raise UsageError(
            f"dataset {ds.root} has no chained pairs (option chain={chain_id}); run "
            "`huron-data chain --materialize K` first, or view without a chain"
        ) from err
    if not isinstance(chain_id, int) or not 0 <= chain_id < pairs.num_rows:
        raise UsageError(
            f"dataset {ds.root} has {pairs.num_rows} chained pairs; no chain {chain_id!r} "
            f"(chain ids are 0..{pairs.num_rows - 1}, the pair_id of derived/chain_pairs.parquet)"
        )
    return pairs.slice(chain_id, 1).to_pylist()[0]


def _odometry_poses(ds: Dataset, episode: str) -> np.ndarray:
    t = _sorted(ds.table("odometry", episode, columns=["t_ns", "x", "y", "yaw"]))
    return np.stack([_numpy(t, c, float) for c in ("x", "y", "yaw")], axis=-1).reshape(-1, 3)


def _frame_pose(ds: Dataset, episode: str, camera: str, frame_index: int) -> np.ndarray:
    f = ds.frames(episode, camera)
    idx = np.flatnonzero(_numpy(f, "frame_index", np.int64) == frame_index)
    if not len(idx) or f["x"][int(idx[0])].as_py() is None:
        raise DatasetError(
            f"episode {episode!r} camera {camera!r} frame {frame_index} has no pose; re-run `huron-data chain`"
        )
    return np.array([f[c][int(idx[0])].as_py() for c in ("x", "y", "yaw")], dtype=float)


def chain_view(ds: Dataset, chain_id: int, episode: str) -> ChainView:
    """Pair ``chain_id`` in the odom frame of ``episode`` (its current or its goal episode).

    As in ``huron-data plot --chain``: s_g is mapped into s_c's odom frame through the match,
    ``T_oc_og = T_oc_anchor . T_c_g . T_og_anchor^-1``; viewing s_g maps everything by the inverse.
    """
    pr = chain_pair(ds, chain_id)
    if episode not in (pr["current_episode_id"], pr["goal_episode_id"]):
        raise UsageError(
            f"chain {chain_id} pairs episodes {pr['current_episode_id']!r} and "
            f"{pr['goal_episode_id']!r}, not {episode!r}; view one of them with it"
        )
    matches, anchors = ds.derived_table("chain_matches"), ds.derived_table("chain_anchors")
    mt = matches.slice(int(pr["match_id"]), 1).to_pylist()[0]
    ac = anchors.slice(int(mt["current_anchor_id"]), 1).to_pylist()[0]
    ag = anchors.slice(int(mt["goal_anchor_id"]), 1).to_pylist()[0]
    anchor_c = np.array([ac["odom_x"], ac["odom_y"], ac["odom_yaw"]])
    anchor_g = np.array([ag["odom_x"], ag["odom_y"], ag["odom_yaw"]])
    T_oc_og = se2_compose(se2_compose(anchor_c, np.array([mt["x"], mt["y"], mt["yaw"]])), se2_inverse(anchor_g))
    T_view_oc = np.zeros(3) if episode == pr["current_episode_id"] else se2_inverse(T_oc_og)
    T_view_og = se2_compose(T_view_oc, T_oc_og)
    cur = se2_compose(T_view_oc, _frame_pose(ds, pr["current_episode_id"], ac["camera"], int(pr["current_frame"])))
    T_gt = np.array([pr["x"], pr["y"], pr["yaw"]], dtype=float)
    T_base_tag = unflatten_se3(np.asarray(ac["T_base_tag"]))
    tag = se2_to_se3(se2_compose(T_view_oc, anchor_c)) @ T_base_tag
    return ChainView(
        pair_id=int(chain_id),
        tag_id=int(pr["tag_id"]),
        current_episode_id=pr["current_episode_id"],
        goal_episode_id=pr["goal_episode_id"],
        current_path=se2_compose(T_view_oc, _odometry_poses(ds, pr["current_episode_id"])),
        goal_path=se2_compose(T_view_og, _odometry_poses(ds, pr["goal_episode_id"])),
        current_pose=cur,
        current_t_ns=int(pr["current_t_ns"]),
        subgoal_pose=se2_compose(cur, T_gt),
        goal_t_ns=int(pr["goal_t_ns"]),
        tag_xy=tag[:2, 3].copy(),
        T_gt=T_gt,
    )


__all__ = [
    "ChainView",
    "EpisodeScene",
    "INTERACTION_COLOR",
    "LASER_FRAMES",
    "ODOM_FRAME",
    "PALETTE",
    "SensorFrame",
    "Stream",
    "Track",
    "chain_pair",
    "chain_view",
    "check_scene",
    "panorama_warning",
    "track_color",
]


def check_scene(scene: EpisodeScene, done: str) -> list[str]:
    """What a viewer checks of an episode before it writes anything: every camera's image size and every panorama
    camera's model (a usage error here, before the output is touched); the warnings, for an episode without
    pedestrian tracks (``done``: what the viewer does instead, "shown", "exported") or without a panorama camera."""
    for cam in scene.cameras:
        scene.image_wh(cam)
    for cam in scene.panorama_cameras:
        scene.camera_model(cam)
    warnings = []
    if not scene.has("pedestrians"):
        warnings.append(
            f"episode {scene.episode!r} has no pedestrian tracks (run `huron-data pedestrians`); {done} without them"
        )
    missing = panorama_warning(scene)
    if missing:
        warnings.append(missing)
    return warnings


def panorama_warning(scene: EpisodeScene) -> str | None:
    """With ``panorama``, the warning for an episode that has no dual-fisheye camera to reproject."""
    if not scene.panorama or scene.panorama_cameras:
        return None
    models = ", ".join(f"{c}: {scene.meta.cameras[c].model}" for c in scene.cameras) or "no camera"
    return f"episode {scene.episode!r} has no dual-fisheye camera with frames ({models}); no panorama added"
