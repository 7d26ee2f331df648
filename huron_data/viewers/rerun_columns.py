"""An :class:`~huron_data.viewers.scene.EpisodeScene` as Rerun columns: what ``huron-data view`` sends.

The layout (entity paths, components, the ``t_ns`` timeline) is drawn in :mod:`huron_data.viewers.rerun`. Each
entity's rows are converted at once, with NumPy over all of them and one call of Rerun's ``Archetype.columns``
(:class:`Rows`), and sent with ``send_columns`` in :class:`Batch` objects of at most :data:`BATCH_BYTES` and
:data:`BATCH_ROWS` rows each. The size matters to Rerun's file writer, which compresses and copies each chunk
whole: on this episode's images it writes chunks of about a megabyte at close to the speed of a copy, chunks of
tens of megabytes several times slower, and one chunk per row pays a fixed cost per row. Scans and images, most of
the bytes, are built batch by batch when sent (the images are read one batch at a time); the batches go out in the
order of their first instant, so a live viewer fills up roughly in time order.

The static part (the robot's body, the extrinsics, the plot styles, the anchors, the graph, the chain) is logged
once with ``rr.log``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np
import pyarrow as pa

from huron_data.geometry import matrix_to_quat
from huron_data.viewers.scene import INTERACTION_COLOR, Boxes, EpisodeScene, Stream, Track, track_color

TIMELINE = "t_ns"
PATH_PIECE_S = 5.0
PATH_HEAD_S = 0.5
HOLD_S = 0.5  # a pedestrian or tag detection stays drawn this long after its last sample
TAG_HALF_SIZES = (0.1, 0.1, 0.005)  # AR tag boxes in the tag frame (the tag plane is its x-y plane)
PEDESTRIAN_RADIUS_M = 0.25
BATCH_BYTES = 1 << 20
BATCH_ROWS = 4096  # as Rerun's own chunks (RERUN_CHUNK_MAX_ROWS)

PATH_COLOR = (60, 60, 60)
SCAN_COLOR = (0, 170, 255)
TAG_COLOR = (250, 120, 0)
UNTRACKED_BOX_COLOR = (200, 200, 200)
POINT_BYTES = 12  # a Position3D: three float32


@dataclass(frozen=True)
class Timestamps:
    """Rows' instants on the :data:`TIMELINE` as Rerun's ``TimeColumnLike``: a zero-copy slice of the entity's
    timestamps, converted once (``rr.TimeColumn`` converts its values again for every batch)."""

    times: pa.TimestampArray

    def timeline_name(self) -> str:
        return TIMELINE

    def as_arrow_array(self) -> pa.TimestampArray:
        return self.times


@dataclass(frozen=True)
class Batch:
    """Rows of one entity, sent as one chunk: their instants (``index``, the first at ``first_ns``) and
    ``columns()``, which builds the component columns when the batch is sent; ``frames``: the camera frames in it
    (the progress bar's unit); ``counted``: whether its rows count in the report's rows per entity (a track's
    Clear does not)."""

    path: str
    first_ns: int
    index: Timestamps
    columns: Callable[[], Any]
    frames: int = 0
    counted: bool = True

    def __len__(self) -> int:
        return len(self.index.times)


@dataclass(frozen=True)
class SlicedColumn:
    """Rows of one component, ready to send: what ``send_columns`` reads of a column (a ``ComponentColumn``'s
    ``component_descriptor()`` and ``as_arrow_array()``), over a zero-copy slice of a list array. A
    ``ComponentColumn`` rebuilds its list array from offsets at every send; this one is a slice."""

    descriptor: Any
    lists: pa.ListArray

    def component_descriptor(self) -> Any:
        return self.descriptor

    def as_arrow_array(self) -> pa.ListArray:
        return self.lists


class Rows:
    """Component columns of many rows, converted once by Rerun's own ``Archetype.columns`` and handed out a range
    of rows at a time (``rows(r)``): a track, a path piece or a batch is a slice, not a conversion of its own."""

    def __init__(self, columns: Any):
        self._lists = [(c.component_descriptor(), c.as_arrow_array()) for c in columns]

    def __call__(self, rows: slice) -> list[SlicedColumn]:
        return [SlicedColumn(descriptor, lists[rows]) for descriptor, lists in self._lists]


class NumpyColumns:
    """An archetype's component columns built straight from NumPy arrays, for data converted batch by batch: the
    descriptors and Arrow types come once from Rerun's own ``Archetype.columns`` (of no rows), and a batch's
    arrays are wrapped, not converted again (on a scan's points Rerun's conversion costs more than computing
    them). ``columns(lengths, field=values, ...)``: rows of ``lengths`` values each."""

    def __init__(self, template: Any):
        self._fields: dict[str, tuple[Any, pa.DataType]] = {}
        for c in template:
            descriptor = c.component_descriptor()
            self._fields[descriptor.component.split(":")[-1]] = (descriptor, c.as_arrow_array().type)

    def __call__(self, lengths: np.ndarray, **values: np.ndarray) -> list[SlicedColumn]:
        offsets = pa.array(np.r_[0, np.cumsum(lengths)].astype(np.int32))
        out = []
        for name, array in values.items():
            descriptor, lists_type = self._fields[name]
            item = lists_type.value_type
            flat = np.ascontiguousarray(array).reshape(-1)
            if pa.types.is_fixed_size_list(item):
                inner = pa.FixedSizeListArray.from_arrays(pa.array(flat, type=item.value_type), type=item)
            else:
                inner = pa.array(flat, type=item)
            out.append(SlicedColumn(descriptor, pa.ListArray.from_arrays(offsets, inner, type=lists_type)))
        return out


def batch_slices(row_bytes: np.ndarray | int, rows: int) -> list[slice]:
    """``rows`` consecutive rows cut into slices of at most :data:`BATCH_ROWS` rows and :data:`BATCH_BYTES` bytes
    (a row larger than that: a slice of its own); ``row_bytes``: each row's size, estimated, or one size for all."""
    if np.ndim(row_bytes) == 0:
        step = min(BATCH_ROWS, max(1, BATCH_BYTES // max(int(row_bytes), 1)))
        return [slice(a, min(a + step, rows)) for a in range(0, rows, step)]
    ends = np.cumsum(np.asarray(row_bytes, dtype=np.int64))
    out = []
    a = 0
    while a < rows:
        before = int(ends[a - 1]) if a else 0
        b = int(np.searchsorted(ends, before + BATCH_BYTES, side="right"))
        b = min(max(b, a + 1), a + BATCH_ROWS)
        out.append(slice(a, b))
        a = b
    return out


def _rgb(colors: np.ndarray) -> np.ndarray:
    """[N, 3] uint8 as Rerun's packed 0xRRGGBBAA colours (opaque), without its per-element conversion."""
    c = np.asarray(colors, dtype=np.uint32).reshape(-1, 3)
    return (c[:, 0] << 24) | (c[:, 1] << 16) | (c[:, 2] << 8) | np.uint32(0xFF)


def _xyz(xy: np.ndarray, z: float | np.ndarray = 0.0) -> np.ndarray:
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    return np.column_stack([xy, np.broadcast_to(z, (len(xy),))]).astype(np.float32)


def _strips(rr: Any, points: np.ndarray, lengths: Sequence[int] | np.ndarray) -> pa.Array:
    """Line strips as one Arrow array (points [P, 3] float32, cut into ``lengths``): no per-strip conversion."""
    dtype = rr.components.LineStrip3DBatch([]).as_arrow_array().type
    inner = pa.FixedSizeListArray.from_arrays(
        pa.array(np.ascontiguousarray(points, np.float32).reshape(-1)), type=dtype.value_type
    )
    offsets = pa.array(np.r_[0, np.cumsum(lengths)].astype(np.int32))
    return pa.ListArray.from_arrays(offsets, inner, type=dtype)


def _ranges(starts: np.ndarray, stops: np.ndarray, step: np.ndarray | int = 1) -> np.ndarray:
    """``np.concatenate([np.arange(a, b, k) for a, b, k in zip(starts, stops, step)])`` in one pass (``a <= b``)."""
    starts, step = np.asarray(starts, np.int64), np.broadcast_to(np.asarray(step, np.int64), np.shape(starts))
    counts = -(-(np.asarray(stops, np.int64) - starts) // step)
    within = np.arange(int(counts.sum()), dtype=np.int64) - np.repeat(np.cumsum(counts) - counts, counts)
    return np.repeat(starts, counts) + np.repeat(step, counts) * within


def scan_points(scan: Stream, rows: slice, T_base_laser: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`EpisodeScene.scan_points <huron_data.viewers.scene.EpisodeScene.scan_points>` (the valid beams of
    scans ``rows`` in the base frame: float32 [P, 3], points per scan), the same float64 arithmetic in fewer
    operations: when the scans share one fan (angle_min, angle_increment), as a LiDAR's do, its beams' cos and sin
    once, not once per point; and the transform as plain products, not a matrix product (OpenBLAS starts threads
    for that, which spin after every call on the cores Rerun's file writer needs)."""
    r = scan["ranges"][rows]
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(r) & (r >= scan["range_min"][rows, None]) & (r <= scan["range_max"][rows, None])
    a, d = scan["angle_min"][rows], scan["angle_increment"][rows]
    if len(a) and (a == a[0]).all() and (d == d[0]).all():
        a, d = a[:1], d[:1]
    ang = a[:, None].astype(np.float64) + np.arange(r.shape[1], dtype=np.float64)[None, :] * d[:, None]
    rf = r.astype(np.float64)
    x, y = (rf * np.cos(ang))[ok], (rf * np.sin(ang))[ok]
    out = np.empty((len(x), 3), np.float32)
    for i in range(3):  # (T @ [x, y, 0, 1])_i
        out[:, i] = T_base_laser[i, 0] * x + T_base_laser[i, 1] * y + T_base_laser[i, 3]
    return out, ok.sum(axis=1).astype(np.int64)


class EpisodeColumns:
    """The Rerun rows of one scene: :meth:`static` (logged once) and :meth:`batches` (the temporal streams)."""

    def __init__(self, rr: Any, scene: EpisodeScene):
        self.rr = rr
        self.scene = scene
        self.hold_ns = int(HOLD_S * 1e9)

    # ---------------------------------------------------------------- static
    def static(self) -> Iterator[tuple[str, tuple[Any, ...]]]:
        """(entity path, archetypes) of everything that does not change over the episode."""
        rr, s = self.rr, self.scene
        yield "world", (rr.ViewCoordinates.RIGHT_HAND_Z_UP,)
        yield (
            "world/robot/body",
            (
                rr.Boxes3D(
                    centers=[[0.0, 0.0, 0.15]],
                    half_sizes=[[0.2, 0.18, 0.15]],
                    colors=[(90, 90, 90)],
                    labels=[s.base_frame],
                ),
            ),
        )
        for f in s.sensor_frames:
            yield (
                "world/robot/frames/" + "/".join(f.path),
                (rr.Transform3D(translation=f.xyz, quaternion=f.quat), rr.TransformAxes3D(0.15, show_frame=False)),
            )
        yield "plots/robot/v", (rr.SeriesLines(names="v [m/s]", colors=[(31, 119, 180)]),)
        yield "plots/robot/omega", (rr.SeriesLines(names="omega [rad/s]", colors=[(255, 127, 14)]),)
        if s.tracks:
            yield "plots/pedestrians/nearest_m", (rr.SeriesLines(names="nearest pedestrian [m]"),)
        for side, color in (("left", (214, 39, 40)), ("right", (44, 160, 44))):
            if len(s.bumper):
                yield f"plots/bumper/{side}", (rr.SeriesLines(names=f"bumper {side}", colors=[color]),)
        if s.anchors:
            T = np.stack([a["T_odom_tag"] for a in s.anchors])
            yield (
                "world/anchors",
                (
                    rr.Boxes3D(
                        centers=T[:, :3, 3],
                        quaternions=matrix_to_quat(T[:, :3, :3]),
                        half_sizes=[TAG_HALF_SIZES] * len(T),
                        colors=[(250, 200, 0)] * len(T),
                        labels=[f"anchor tag {a['tag_id']} pass {a['pass_index']}" for a in s.anchors],
                    ),
                ),
            )
        g = s.graph
        if g is not None and len(g["node"]):
            yield (
                "world/graph/nodes",
                (
                    rr.Points3D(
                        _xyz(g["xy"]),
                        radii=0.08,
                        colors=[(120, 120, 220)],
                        labels=[str(n) for n in g["node"]],
                        show_labels=False,
                    ),
                ),
            )
            if len(g["edges"]):
                pos = {int(n): g["xy"][i] for i, n in enumerate(g["node"])}
                strips = [_xyz(np.stack([pos[int(a)], pos[int(b)]])) for a, b in g["edges"]]
                yield "world/graph/edges", (rr.LineStrips3D(strips, radii=0.02, colors=[(120, 120, 220)]),)
        yield from self._chain()

    def _chain(self) -> Iterator[tuple[str, tuple[Any, ...]]]:
        """With ``chain``: both trajectories, the tag, the current pose and the subgoal."""
        rr, c = self.rr, self.scene.chain
        if c is None:
            return
        # the trajectories are named by their entities (current_path: s_c, goal_path: s_g), unlabelled in 3D
        for name, path, color in (
            ("current_path", c.current_path, (31, 119, 180)),
            ("goal_path", c.goal_path, (255, 127, 14)),
        ):
            yield f"world/chain/{name}", (rr.LineStrips3D([_xyz(path[:, :2])], radii=0.03, colors=[color]),)
        yield (
            "world/chain/tag",
            (rr.Points3D(_xyz(c.tag_xy[None]), radii=0.12, colors=[(250, 200, 0)], labels=[f"tag {c.tag_id}"]),),
        )
        for name, pose, color in (
            ("current", c.current_pose, (44, 160, 44)),
            ("subgoal", c.subgoal_pose, (214, 39, 40)),
        ):
            label = (
                f"subgoal: T_gt {c.T_gt[0]:.2f}, {c.T_gt[1]:.2f} m, {np.degrees(c.T_gt[2]):.0f} deg"
                if name == "subgoal"
                else f"chain {c.pair_id}: current"
            )
            yield (
                f"world/chain/{name}",
                (
                    rr.Arrows3D(
                        origins=_xyz(pose[None, :2]),
                        vectors=[[0.6 * np.cos(pose[2]), 0.6 * np.sin(pose[2]), 0.0]],
                        colors=[color],
                        radii=0.04,
                        labels=[label],
                    ),
                ),
            )

    # ---------------------------------------------------------------- temporal
    def batches(self) -> list[Batch]:
        """Every temporal stream's batches, in the order of their first instant (ties: in the order planned)."""
        planned = [
            *self._robot(),
            *self._path(),
            *self._scan(),
            *self._ar(),
            *self._pedestrians(),
            *self._plots(),
            *self._cameras(),
        ]
        firsts = np.array([b.first_ns for b in planned], dtype=np.int64)
        return [planned[i] for i in np.argsort(firsts, kind="stable")]

    def _cut(
        self,
        path: str,
        t_ns: np.ndarray,
        row_bytes: np.ndarray | int,
        columns: Callable[[slice], Any],
        first: int = 0,
        frames: bool = False,
    ) -> list[Batch]:
        """``path``'s rows at ``t_ns`` in batches; ``columns(rows)`` builds the columns of ``rows`` (counted from
        ``first``: the entity's rows in columns shared with other entities); ``frames``: rows are camera frames."""
        times = pa.array(np.asarray(t_ns, np.int64), pa.timestamp("ns"))
        return [
            Batch(
                path,
                int(t_ns[r.start]),
                Timestamps(times[r]),
                partial(columns, slice(first + r.start, first + r.stop)),
                r.stop - r.start if frames else 0,
            )
            for r in batch_slices(row_bytes, len(t_ns))
        ]

    def _robot(self) -> list[Batch]:
        o = self.scene.odometry
        xyz = np.column_stack([o["x"], o["y"], o["z"]])
        rows = Rows(self.rr.Transform3D.columns(translation=xyz, quaternion=o["quat"]))
        return self._cut("world/robot", o.t_ns, 28, rows)

    def _path(self) -> list[Batch]:
        """The path so far: each complete :data:`PATH_PIECE_S` piece once, at its last row (reaching the next
        piece's first row, so the pieces join), and the open piece every :data:`PATH_HEAD_S`."""
        o = self.scene.odometry
        if not len(o):
            return []
        pts = np.column_stack([o["x"], o["y"], o["z"]]).astype(np.float32)
        piece = (o.t_ns - self.scene.lo_ns) // int(PATH_PIECE_S * 1e9)
        head = (o.t_ns - self.scene.lo_ns) // int(PATH_HEAD_S * 1e9)

        def strips(rows: np.ndarray, extra: int) -> tuple[Rows, np.ndarray]:
            """Per row the path from the start of its piece to ``extra`` rows past it, and the strips' lengths."""
            starts = np.searchsorted(piece, piece[rows], side="left")
            lengths = rows + 1 + extra - starts
            n = len(rows)
            columns = self.rr.LineStrips3D.columns(
                strips=_strips(self.rr, pts[_ranges(starts, rows + 1 + extra)], lengths),
                colors=[PATH_COLOR] * n,
                radii=[0.02] * n,
            )
            return Rows(columns), lengths

        out = []
        last = np.flatnonzero(piece[1:] != piece[:-1])  # of each complete piece
        if len(last):
            pieces, _ = strips(last, 1)
            for j, e in enumerate(last):
                out += self._cut(f"world/path/piece_{int(piece[e]):04d}", o.t_ns[e : e + 1], 0, pieces, j)
        rows = np.flatnonzero(np.r_[True, head[1:] != head[:-1]] | (np.arange(len(o)) == len(o) - 1))
        heads, lengths = strips(rows, 0)
        return out + self._cut("world/path/head", o.t_ns[rows], POINT_BYTES * lengths, heads)

    def _scan(self) -> list[Batch]:
        """The valid beams of each scan in the base frame, built batch by batch (they are most of the bytes after
        the images)."""
        rr, s = self.rr, self.scene.scan
        if not len(s):
            return []
        color = _rgb(np.array([SCAN_COLOR]))[0]
        T = self.scene.T_base_laser
        points = NumpyColumns(
            rr.Points3D.columns(
                positions=np.zeros((0, 3), np.float32), colors=np.zeros(0, np.uint32), radii=np.zeros(0, np.float32)
            )
        )

        def columns(r: slice) -> list[SlicedColumn]:
            pts, lengths = scan_points(s, r, T)
            n = len(pts)
            return points(lengths, positions=pts, colors=np.full(n, color), radii=np.full(n, 0.03, np.float32))

        # a beam's point, colour and radius: 20 bytes; every beam is counted, valid or not
        return self._cut("world/robot/scan", s.t_ns, 20 * s["ranges"].shape[1], columns)

    def _ar(self) -> list[Batch]:
        """Per AlvarMarkers message its tags; after the last message of a run, an empty row :data:`HOLD_S` later
        (the tags stay drawn that long)."""
        ar, groups = self.scene.ar_detections, self.scene.ar_groups
        if not groups:
            return []
        t = np.array([g for g, _ in groups], dtype=np.int64)
        count = np.array([r.stop - r.start for _, r in groups], dtype=np.int64)
        gap = np.r_[t[1:] - t[:-1], np.iinfo(np.int64).max]
        held = (gap > self.hold_ns) & (t + self.hold_ns < self.scene.hi_ns)
        # the rows in time order: each message, then its hold row (no tags) where it has one
        keep = np.column_stack([np.ones_like(held), held])
        times = np.column_stack([t, t + self.hold_ns])[keep]
        lengths = np.column_stack([count, np.zeros_like(count)])[keep]
        idx = np.concatenate([np.arange(r.start, r.stop) for _, r in groups])
        n = len(idx)
        rows = Rows(
            self.rr.Boxes3D.columns(
                centers=ar["xyz"][idx],
                quaternions=ar["quat"][idx],
                half_sizes=np.tile(np.array([TAG_HALF_SIZES], np.float32), (n, 1)),
                colors=np.full(n, _rgb(np.array([TAG_COLOR]))[0]),
                labels=[f"tag {int(k)}" for k in ar["tag_id"][idx]],
            ).partition(lengths)
        )
        return self._cut("world/robot/ar_detections", times, 60 * lengths + 8, rows)

    def _pedestrians(self) -> list[Batch]:
        """Per track its position per row (red and larger while interacting, labelled with the distance then), its
        trail, and a recursive Clear :data:`HOLD_S` after its end (a track cut by the scene's end stays). All tracks'
        rows are converted at once; a track's batches are slices of them."""
        rr, tracks = self.rr, self.scene.tracks
        if not tracks:
            return []
        sizes = np.array([len(tr.t_ns) for tr in tracks], dtype=np.int64)
        first = np.r_[0, np.cumsum(sizes)[:-1]]
        close = np.concatenate([tr.close for tr in tracks])
        base = np.repeat(np.array([track_color(tr.track_id) for tr in tracks], np.uint8), sizes, axis=0)
        xyz = _xyz(np.concatenate([tr.xy for tr in tracks]))
        # each row labelled with its track id, and while interacting with the distance too
        labels = np.repeat(np.array([str(tr.track_id) for tr in tracks], dtype=object), sizes)
        ids = np.repeat([tr.track_id for tr in tracks], sizes)
        near = np.flatnonzero(close)
        distance = np.concatenate([tr.distance for tr in tracks])
        labels[near] = [f"{i} ({d:.1f} m)" for i, d in zip(ids[near], distance[near])]
        points = Rows(
            rr.Points3D.columns(
                positions=xyz,
                colors=_rgb(np.where(close[:, None], np.array(INTERACTION_COLOR, np.uint8), base)),
                radii=np.where(close, 1.4 * PEDESTRIAN_RADIUS_M, PEDESTRIAN_RADIUS_M).astype(np.float32),
                labels=labels.tolist(),
            )
        )
        trails, trail_bytes = self._trails(tracks, xyz, base, first)
        clear = Rows(rr.Clear.columns(is_recursive=[True]))
        out = []
        for tr, a, n in zip(tracks, first, sizes):
            path = f"world/pedestrians/{tr.track_id}"
            out += self._cut(path, tr.t_ns, 48, points, int(a))
            if trails is not None:
                out += self._cut(f"{path}/trail", tr.t_ns, trail_bytes[a : a + n], trails, int(a))
            if tr.end_ns + self.hold_ns < self.scene.hi_ns:
                end = tr.end_ns + self.hold_ns
                stamp = Timestamps(pa.array([end], pa.timestamp("ns")))
                out.append(Batch(path, end, stamp, partial(clear, slice(0, 1)), counted=False))
        return out

    def _trails(
        self, tracks: list[Track], xyz: np.ndarray, base: np.ndarray, first: np.ndarray
    ) -> tuple[Rows | None, np.ndarray]:
        """Every track row's trail (:meth:`Track.trail_rows`: ``trail_stride`` rows apart, ending at the row) as
        line strips, with their sizes; none when trails are off."""
        if self.scene.trail_ns <= 0:
            return None, np.zeros(0, np.int64)
        k = np.concatenate([np.arange(len(tr.t_ns)) for tr in tracks])
        start = np.concatenate([tr.trail_start for tr in tracks])
        stride = np.concatenate([np.full(len(tr.t_ns), tr.trail_stride) for tr in tracks])
        n = (k - start) // stride + 1
        last = np.repeat(first, [len(tr.t_ns) for tr in tracks]) + k  # the row itself, among all tracks' rows
        idx = _ranges(last - (n - 1) * stride, last + 1, stride)
        m = len(k)
        rows = Rows(
            self.rr.LineStrips3D.columns(
                strips=_strips(self.rr, xyz[idx], n), colors=_rgb(base), radii=np.full(m, 0.03, np.float32)
            )
        )
        return rows, POINT_BYTES * n + 8

    def _plots(self) -> list[Batch]:
        o, near, bump = self.scene.odometry, self.scene.nearest_pedestrian, self.scene.bumper
        series = [
            ("plots/robot/v", o.t_ns, o["v"]),
            ("plots/robot/omega", o.t_ns, o["omega"]),
            ("plots/pedestrians/nearest_m", near.t_ns, near["distance"]),
            ("plots/bumper/left", bump.t_ns, bump["left"].astype(float)),
            ("plots/bumper/right", bump.t_ns, bump["right"].astype(float)),
        ]
        out = []
        for path, t_ns, values in series:
            if len(t_ns):
                out += self._cut(path, t_ns, 8, Rows(self.rr.Scalars.columns(scalars=values)))
        return out

    def _cameras(self) -> list[Batch]:
        """Per camera the stored JPEG bytes (and with ``panorama`` the frame as a panorama), read batch by batch,
        and the boxes of every frame (none where it has none) once the camera has any."""
        rr, s = self.rr, self.scene
        out = []
        for cam in s.cameras:
            f = s.frames(cam)
            if not len(f):
                continue
            fidx = f["frame_index"]

            def images(
                r: slice, read: Callable[[str, int], bytes] = s.image, cam: str = cam, fidx: np.ndarray = fidx
            ) -> Any:
                blobs = [read(cam, int(i)) for i in fidx[r]]
                return rr.EncodedImage.columns(blob=blobs, media_type=["image/jpeg"] * len(blobs))

            out += self._cut(f"cameras/{cam}", f.t_ns, f["length"], images, frames=True)
            boxes = s.boxes(cam)
            if boxes:
                out += self._boxes(f"cameras/{cam}/detections", f.t_ns, fidx, boxes)
            if cam in s.panorama_cameras:
                # a panorama is about the size of its frame: the frame's bytes are its estimate
                out += self._cut(f"panoramas/{cam}", f.t_ns, f["length"], partial(images, read=s.panorama_image))
                if boxes:
                    out += self._boxes(f"panoramas/{cam}/detections", f.t_ns, fidx, s.panorama_boxes(cam))
        return out

    def _boxes(self, path: str, t_ns: np.ndarray, fidx: np.ndarray, boxes: dict[int, Boxes]) -> list[Batch]:
        """Per frame ``fidx`` (at ``t_ns``) its boxes (none where it has none), coloured and labelled by track."""
        per = [boxes.get(int(i)) for i in fidx]
        counts = np.array([0 if b is None else len(b.xyxy) for b in per], dtype=np.int64)
        got = [b for b in per if b is not None]
        xyxy = np.concatenate([b.xyxy for b in got]) if got else np.zeros((0, 4))
        tids = np.concatenate([b.track_ids for b in got]) if got else np.zeros(0, np.int64)
        colors = np.array([track_color(int(t)) if t >= 0 else UNTRACKED_BOX_COLOR for t in tids], np.uint8)
        rows = Rows(
            self.rr.Boxes2D.columns(
                centers=(xyxy[:, :2] + xyxy[:, 2:]) / 2,
                half_sizes=(xyxy[:, 2:] - xyxy[:, :2]) / 2,
                colors=_rgb(colors.reshape(-1, 3)),
                labels=[str(t) if t >= 0 else "-" for t in tids],
            ).partition(counts)
        )
        return self._cut(path, t_ns, 24 * counts + 8, rows)


__all__ = [
    "BATCH_BYTES",
    "BATCH_ROWS",
    "HOLD_S",
    "TIMELINE",
    "Batch",
    "EpisodeColumns",
    "batch_slices",
]
