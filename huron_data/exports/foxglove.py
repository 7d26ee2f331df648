"""``export --format foxglove``: one MCAP per episode with Foxglove's well-known schemas, and a layout.

The Foxglove app (and any MCAP reader) opens the files as they are::

    OUT/
      huron_export.json        marker + provenance: format, options, source, per-episode file, key and counts, status
      layout.json              a Foxglove layout: cameras with boxes on top, the 3D scene and the plots below
      README.md                how it was made and how to open it
      <episode>.mcap           the episode, chunked, with message and chunk indexes, a summary and CRCs

Topics (message time = log time ``t_ns``; protobuf with the schemas of ``foxglove-sdk``):

==========================  ===========================  ==============================================
topic                       schema                       what
==========================  ===========================  ==============================================
/camera/<camera>/image      foxglove.CompressedImage     the stored JPEG bytes, copied, not re-encoded (as recorded:
                                                         a dual-fisheye camera's raw two-lens image)
/camera/<camera>/boxes      foxglove.ImageAnnotations    per frame: the camera boxes of ``detections``, track ids
/camera/<camera>/panorama/  foxglove.CompressedImage,    with ``panorama``, per dual-fisheye camera: the frame as a
  image, boxes              foxglove.ImageAnnotations    2:1 equirectangular panorama, the boxes mapped into it
/scan                       foxglove.LaserScan           the ranges as recorded, in the laser frame
/tf                         foxglove.FrameTransforms     per odometry message: odom -> base_link
/tf_static                  foxglove.FrameTransforms     once: the extrinsics (base_link -> sensors)
/robot/path                 foxglove.PosesInFrame        once a second: the path so far (odom)
/pedestrians                foxglove.SceneUpdate         per tracked instant: a cylinder, id and trail per track
/ar/detections              foxglove.SceneUpdate         per AlvarMarkers message: the tags as cubes (base_link)
/ar/anchors, /graph, /chain foxglove.SceneUpdate         once: the chain anchors, the topological graph, a pair
/robot/velocity             huron.RobotVelocity (JSON)   v, omega from the odometry poses
/pedestrians/nearest        huron.NearestPedestrian      distance of the nearest pedestrian (m)
/bumper                     huron.Bumper (JSON)          left, right pressed
==========================  ===========================  ==============================================

Each episode is written under ``OUT/.staging`` by the foxglove-sdk MCAP writer (Rust), fsynced and renamed into
place; the marker lists it with the key of the options and of its source, so a second run skips it, and says
``complete`` only when every episode is there. One task per episode runs on the one runner.
"""

from __future__ import annotations

import errno
import hashlib
import json
import logging
import math
import os
import shlex
import time
from collections.abc import Callable, Iterator
from contextlib import closing, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from huron_data import __version__
from huron_data.errors import DiskFullError, HuronError, ProcessingError, UsageError
from huron_data.format.io import (
    caused_by_disk_full,
    commit_rename,
    disk_full_as_error,
    disk_full_error,
    fsync_dir,
    fsync_file,
    is_leftover_temp,
    mentions_disk_full,
    nearly_full,
    remove_leftover_temps,
    remove_tree,
    write_bytes_atomic,
    write_json_atomic,
)
from huron_data.format.layout import STAGING_DIR
from huron_data.format.manifest import LOCK_FILE, WRITER_LOCK_FILE, writer_lock
from huron_data.format.paths import check_output_dir
from huron_data.format.reader import Dataset
from huron_data.format.versions import EXPORT
from huron_data.geometry import matrix_to_quat
from huron_data.runner import Executor, Task, make_executor, run_tasks
from huron_data.stage import EpisodeResult, StageOptions, StageReport, check_episodes, how
from huron_data.viewers.panorama import PANORAMA_MODELS
from huron_data.viewers.scene import (
    INTERACTION_COLOR,
    ODOM_FRAME,
    EpisodeScene,
    check_scene_window,
    is_whole,
    panorama_warning,
    track_color,
)

EXPORT_FORMAT = "foxglove"
MARKER = "huron_export.json"
LAYOUT = "layout.json"
COMPRESSIONS = ("none", "lz4", "zstd")
WINDOW_S = 1.0
PATH_PERIOD_S = 1.0
PATH_STEP_S = 0.5
HOLD_S = 0.5
PEDESTRIAN_HEIGHT_M = 1.7
PEDESTRIAN_RADIUS_M = 0.25
TAG_SIZE_M = (0.2, 0.2, 0.01)
INSTALL_HINT = "pip install 'huron-data[foxglove]'"

JSON_SCHEMAS: dict[str, tuple[str, dict[str, Any]]] = {
    "/robot/velocity": (
        "huron.RobotVelocity",
        {
            "type": "object",
            "title": "huron.RobotVelocity",
            "properties": {
                "v": {"type": "number", "description": "forward speed from the odometry poses, m/s"},
                "omega": {"type": "number", "description": "yaw rate from the odometry poses, rad/s"},
            },
        },
    ),
    "/pedestrians/nearest": (
        "huron.NearestPedestrian",
        {
            "type": "object",
            "title": "huron.NearestPedestrian",
            "properties": {"distance_m": {"type": "number", "description": "nearest pedestrian to base_link, m"}},
        },
    ),
    "/bumper": (
        "huron.Bumper",
        {
            "type": "object",
            "title": "huron.Bumper",
            "properties": {"left": {"type": "boolean"}, "right": {"type": "boolean"}},
        },
    ),
}


def import_foxglove() -> Any:
    """The ``foxglove`` SDK module, or one line saying how to install it."""
    try:
        import foxglove
        import foxglove.messages  # noqa: F401
    except ImportError as err:
        raise UsageError(f"the foxglove export needs the Foxglove SDK (foxglove-sdk 0.30): {INSTALL_HINT}") from err
    return foxglove


@dataclass(frozen=True)
class FoxgloveExportOptions(StageOptions):
    """Where (``out``: new, empty, or an earlier foxglove export) and what: ``episodes`` (default all), cut to
    ``[start_s, end_s)`` seconds from each start, ``images`` ``full`` or ``small``, pedestrian trails of ``trail_s``
    seconds, the chained pair ``chain`` drawn in its two episodes, with ``panorama`` each dual-fisheye camera also
    as a 2:1 equirectangular panorama (its boxes mapped through the model), chunk ``compression`` (JPEGs do not
    shrink: ``none`` is the fastest). ``workers`` episodes are written at once."""

    out: Path
    episodes: tuple[str, ...] = ()
    chain: int | None = None
    start_s: float | None = None
    end_s: float | None = None
    images: str = "full"
    trail_s: float = 2.0
    panorama: bool = False
    compression: str = "none"
    workers: int = how(1)

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", Path(self.out))
        if isinstance(self.episodes, str):
            object.__setattr__(self, "episodes", (self.episodes,))
        object.__setattr__(self, "episodes", tuple(self.episodes))
        super().__post_init__()

    def validate(self) -> None:
        if not all(isinstance(e, str) and e for e in self.episodes):
            self.fail("episodes", f"must be episode ids, not {self.episodes!r}")
        check_scene_window(self)
        if self.compression not in COMPRESSIONS:
            self.fail("compression", f"must be one of {', '.join(COMPRESSIONS)}, not {self.compression!r}")
        if not is_whole(self.workers) or self.workers < 1:
            self.fail("workers", f"must be a whole number of at least 1, not {self.workers!r}")

    @property
    def episode_key(self) -> str:
        """What decides one episode's file: every option but where the export goes and which episodes."""
        d = {k: v for k, v in self.to_json().items() if k not in ("out", "episodes")}
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


@dataclass
class FoxgloveExportReport(StageReport):
    """What an export wrote: per episode ``done`` (``value``: ``file``, ``bytes``, ``image_bytes``, ``messages`` per
    topic), ``skipped`` (already exported with the same options from the same source) or ``failed``."""

    stage: ClassVar[str] = "export_foxglove"

    out: Path = field(default_factory=Path)
    files: list[Path] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def bytes(self) -> int:
        return sum(int(r.value.get("bytes", 0)) for r in self.done)

    @property
    def image_bytes(self) -> int:
        return sum(int(r.value.get("image_bytes", 0)) for r in self.done)


# --------------------------------------------------------------------------- messages


def _num(value: float) -> str:
    """A JSON number (null where not finite): the scalar topics are formatted directly, not through json.dumps."""
    v = float(value)
    return repr(v) if math.isfinite(v) else "null"


def _bool(value: bool) -> str:
    return "true" if value else "false"


class _Messages:
    """Builders of the Foxglove messages of one episode (the SDK's message classes, imported once)."""

    def __init__(self, fg: Any):
        self.fm = fg.messages

    def ts(self, t_ns: int) -> Any:
        t = int(t_ns)
        return self.fm.Timestamp(sec=t // 1_000_000_000, nsec=t % 1_000_000_000)

    def color(self, rgb: tuple[int, int, int], a: float = 1.0) -> Any:
        return self.fm.Color(r=rgb[0] / 255.0, g=rgb[1] / 255.0, b=rgb[2] / 255.0, a=a)

    def pose(self, xyz: Any, quat: Any = (0.0, 0.0, 0.0, 1.0)) -> Any:
        fm = self.fm
        return fm.Pose(
            position=fm.Vector3(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
            orientation=fm.Quaternion(x=float(quat[0]), y=float(quat[1]), z=float(quat[2]), w=float(quat[3])),
        )

    def planar_pose(self, x: float, y: float, yaw: float, z: float = 0.0) -> Any:
        return self.pose((x, y, z), (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)))

    def transform(self, t_ns: int, parent: str, child: str, xyz: Any, quat: Any) -> Any:
        fm = self.fm
        return fm.FrameTransform(
            timestamp=self.ts(t_ns),
            parent_frame_id=parent,
            child_frame_id=child,
            translation=fm.Vector3(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
            rotation=fm.Quaternion(x=float(quat[0]), y=float(quat[1]), z=float(quat[2]), w=float(quat[3])),
        )

    def line(
        self,
        pts: np.ndarray,
        rgb: tuple[int, int, int],
        thickness: float = 0.04,
        z: float = 0.02,
        kind: str = "LineStrip",
    ) -> Any:
        fm = self.fm
        return fm.LinePrimitive(
            type=getattr(fm.LinePrimitiveLineType, kind),
            thickness=thickness,
            pose=self.pose((0, 0, 0)),
            color=self.color(rgb),
            points=[fm.Point3(x=float(p[0]), y=float(p[1]), z=z) for p in pts],
        )

    def text(self, xyz: Any, text: str, rgb: tuple[int, int, int] = (255, 255, 255), size: float = 14.0) -> Any:
        return self.fm.TextPrimitive(
            pose=self.pose(xyz), billboard=True, font_size=size, scale_invariant=True, color=self.color(rgb), text=text
        )

    def lifetime(self, seconds: float) -> Any:
        ns = int(round(seconds * 1e9))
        return self.fm.Duration(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


class EpisodeWriter:
    """Writes one :class:`EpisodeScene` into one MCAP file; ``messages`` counts what went to each topic."""

    def __init__(self, fg: Any, scene: EpisodeScene, path: Path, compression: str):
        from foxglove.channels import (
            CompressedImageChannel,
            FrameTransformsChannel,
            ImageAnnotationsChannel,
            LaserScanChannel,
            PosesInFrameChannel,
            SceneUpdateChannel,
        )
        from foxglove.mcap import MCAPCompression, MCAPWriteOptions

        self.fg = fg
        self.scene = scene
        self.m = _Messages(fg)
        self.fm = fg.messages
        self.context = fg.Context()
        ctx = self.context
        self.messages: dict[str, int] = {}
        self.image_bytes = 0
        self.channels: dict[str, Any] = {}
        boxes = scene.has("detections") or scene.has("pedestrians")
        for cam in scene.cameras:
            if len(scene.frames(cam)):
                self.channels[f"/camera/{cam}/image"] = CompressedImageChannel(f"/camera/{cam}/image", context=ctx)
                if boxes:
                    self.channels[f"/camera/{cam}/boxes"] = ImageAnnotationsChannel(f"/camera/{cam}/boxes", context=ctx)
        for cam in scene.panorama_cameras:
            topic = f"/camera/{cam}/panorama/image"
            self.channels[topic] = CompressedImageChannel(topic, context=ctx)
            if boxes:
                topic = f"/camera/{cam}/panorama/boxes"
                self.channels[topic] = ImageAnnotationsChannel(topic, context=ctx)
        protobuf = {
            "/scan": (LaserScanChannel, len(scene.scan)),
            "/tf": (FrameTransformsChannel, len(scene.odometry)),
            "/tf_static": (FrameTransformsChannel, len(scene.sensor_frames)),
            "/robot/path": (PosesInFrameChannel, len(scene.odometry)),
            "/pedestrians": (SceneUpdateChannel, len(scene.tracks)),
            "/ar/detections": (SceneUpdateChannel, len(scene.ar_detections)),
            "/ar/anchors": (SceneUpdateChannel, len(scene.anchors)),
            "/graph": (SceneUpdateChannel, scene.graph is not None and len(scene.graph["node"])),
            "/chain": (SceneUpdateChannel, scene.chain is not None),
        }
        for topic, (cls, present) in protobuf.items():
            if present:
                self.channels[topic] = cls(topic, context=ctx)
        json_present = {
            "/robot/velocity": len(scene.odometry),
            "/pedestrians/nearest": len(scene.tracks),
            "/bumper": len(scene.bumper),
        }
        for topic, (name, schema) in JSON_SCHEMAS.items():
            if json_present[topic]:
                self.channels[topic] = fg.Channel(
                    topic,
                    schema=fg.Schema(name=name, encoding="jsonschema", data=json.dumps(schema).encode()),
                    message_encoding="json",
                    context=ctx,
                )
        self._ped_rows = self._pedestrian_rows()
        self._ped_times = np.array([t for t, _ in self._ped_rows], dtype=np.int64)
        self._path_rows, self._path_keep = self._path_samples()
        o = scene.odometry
        # the path so far reuses the poses built once (messages are immutable: sharing them is safe)
        self._path_poses = [self.m.planar_pose(o["x"][j], o["y"][j], o["yaw"][j], o["z"][j]) for j in self._path_keep]
        self._trail_points: dict[int, list[Any]] = {}
        # opened last, once everything it needs is built, so a failure above leaves no open writer
        comp = {"none": None, "lz4": MCAPCompression.Lz4, "zstd": MCAPCompression.Zstd}[compression]
        self.writer = fg.open_mcap(
            str(path),
            allow_overwrite=True,
            context=ctx,
            writer_options=MCAPWriteOptions(compression=comp, chunk_size=4 << 20, profile=""),
        )

    def close(self) -> None:
        self.writer.close()
        for ch in self.channels.values():
            ch.close()

    # ---------------------------------------------------------------- writing
    def write(self, progress: Callable[[float], None] | None = None) -> None:
        self._static()
        for lo, hi in self.scene.windows(WINDOW_S):
            out: list[tuple[int, int, str, Any]] = []
            image_bytes = self._window(lo, hi, out)
            out.sort(key=lambda e: (e[0], e[1]))
            for t, _, topic, msg in out:
                self._log(topic, t, msg)
            if progress is not None and image_bytes:
                progress(image_bytes)

    def _log(self, topic: str, t_ns: int, msg: Any) -> None:
        self.channels[topic].log(msg, log_time=int(t_ns))
        self.messages[topic] = self.messages.get(topic, 0) + 1

    def _static(self) -> None:
        s, m, fm = self.scene, self.m, self.fm
        t0 = s.lo_ns
        if "/tf_static" in self.channels:
            self._log(
                "/tf_static",
                t0,
                fm.FrameTransforms(
                    transforms=[m.transform(t0, f.parent, f.child, f.xyz, f.quat) for f in s.sensor_frames]
                ),
            )
        if "/ar/anchors" in self.channels:
            entities = []
            for a in s.anchors:
                T = a["T_odom_tag"]
                q = matrix_to_quat(T[:3, :3])
                entities.append(
                    fm.SceneEntity(
                        timestamp=m.ts(t0),
                        frame_id=ODOM_FRAME,
                        id=f"anchor/{a['tag_id']}/{a['pass_index']}",
                        cubes=[
                            fm.CubePrimitive(
                                pose=m.pose(T[:3, 3], q),
                                size=fm.Vector3(x=0.25, y=0.25, z=0.02),
                                color=m.color((250, 200, 0)),
                            )
                        ],
                        texts=[
                            m.text(
                                T[:3, 3] + [0, 0, 0.3],
                                f"anchor tag {a['tag_id']} pass {a['pass_index']}",
                                (250, 200, 0),
                            )
                        ],
                    )
                )
            self._log("/ar/anchors", t0, fm.SceneUpdate(entities=entities))
        g = s.graph
        if "/graph" in self.channels and g is not None:
            pos = {int(n): g["xy"][i] for i, n in enumerate(g["node"])}
            pts = np.array([p for a, b in g["edges"] for p in (pos[int(a)], pos[int(b)])]).reshape(-1, 2)
            self._log(
                "/graph",
                t0,
                fm.SceneUpdate(
                    entities=[
                        fm.SceneEntity(
                            timestamp=m.ts(t0),
                            frame_id=ODOM_FRAME,
                            id="graph",
                            spheres=[
                                fm.SpherePrimitive(
                                    pose=m.pose((x, y, 0.05)),
                                    size=fm.Vector3(x=0.15, y=0.15, z=0.15),
                                    color=m.color((120, 120, 220)),
                                )
                                for x, y in g["xy"]
                            ],
                            lines=[m.line(pts, (120, 120, 220), kind="LineList")] if len(pts) else [],
                        )
                    ]
                ),
            )
        c = s.chain
        if "/chain" in self.channels and c is not None:
            subgoal = f"subgoal: T_gt {c.T_gt[0]:.2f}, {c.T_gt[1]:.2f} m, {np.degrees(c.T_gt[2]):.0f} deg"
            arrows = [
                fm.ArrowPrimitive(
                    pose=m.planar_pose(p[0], p[1], p[2], 0.1),
                    shaft_length=0.5,
                    shaft_diameter=0.06,
                    head_length=0.2,
                    head_diameter=0.15,
                    color=m.color(rgb),
                )
                for p, rgb in ((c.current_pose, (44, 160, 44)), (c.subgoal_pose, (214, 39, 40)))
            ]
            self._log(
                "/chain",
                t0,
                fm.SceneUpdate(
                    entities=[
                        fm.SceneEntity(
                            timestamp=m.ts(t0),
                            frame_id=ODOM_FRAME,
                            id=f"chain/{c.pair_id}",
                            arrows=arrows,
                            lines=[
                                m.line(c.current_path[:, :2], (31, 119, 180)),
                                m.line(c.goal_path[:, :2], (255, 127, 14)),
                            ],
                            spheres=[
                                fm.SpherePrimitive(
                                    pose=m.pose((c.tag_xy[0], c.tag_xy[1], 0.3)),
                                    size=fm.Vector3(x=0.25, y=0.25, z=0.25),
                                    color=m.color((250, 200, 0)),
                                )
                            ],
                            texts=[
                                m.text((c.subgoal_pose[0], c.subgoal_pose[1], 0.5), subgoal),
                                m.text((c.current_pose[0], c.current_pose[1], 0.5), f"current (chain {c.pair_id})"),
                            ],
                        )
                    ]
                ),
            )

    def _window(self, lo: int, hi: int, out: list[tuple[int, int, str, Any]]) -> int:
        s, m, fm = self.scene, self.m, self.fm
        o = s.odometry
        r = o.rows(lo, hi)
        for i in range(r.start, r.stop):
            t = int(o.t_ns[i])
            out.append(
                (
                    t,
                    0,
                    "/tf",
                    fm.FrameTransforms(
                        transforms=[
                            m.transform(t, ODOM_FRAME, s.base_frame, (o["x"][i], o["y"][i], o["z"][i]), o["quat"][i])
                        ]
                    ),
                )
            )
            out.append((t, 1, "/robot/velocity", f'{{"v":{_num(o["v"][i])},"omega":{_num(o["omega"][i])}}}'))
        for k in self._path_rows[(o.t_ns[self._path_rows] >= lo) & (o.t_ns[self._path_rows] < hi)]:
            t = int(o.t_ns[k])
            n = int(np.searchsorted(self._path_keep, k, side="left"))
            here = m.planar_pose(o["x"][k], o["y"][k], o["yaw"][k], o["z"][k])
            out.append(
                (
                    t,
                    2,
                    "/robot/path",
                    fm.PosesInFrame(timestamp=m.ts(t), frame_id=ODOM_FRAME, poses=[*self._path_poses[:n], here]),
                )
            )
        sc = s.scan
        r = sc.rows(lo, hi)
        frame = s.laser_frame or s.base_frame
        for i in range(r.start, r.stop):
            t = int(sc.t_ns[i])
            ranges = sc["ranges"][i]
            a0, inc = float(sc["angle_min"][i]), float(sc["angle_increment"][i])
            out.append(
                (
                    t,
                    3,
                    "/scan",
                    fm.LaserScan(
                        timestamp=m.ts(t),
                        frame_id=frame,
                        pose=m.pose((0, 0, 0)),
                        start_angle=a0,
                        end_angle=a0 + inc * (len(ranges) - 1),
                        ranges=ranges.astype(np.float64).tolist(),
                    ),
                )
            )
        b = s.bumper
        r = b.rows(lo, hi)
        for i in range(r.start, r.stop):
            out.append(
                (int(b.t_ns[i]), 4, "/bumper", f'{{"left":{_bool(b["left"][i])},"right":{_bool(b["right"][i])}}}')
            )
        self._pedestrians(lo, hi, out)
        self._ar(lo, hi, out)
        return self._cameras(lo, hi, out)

    def _path_samples(self) -> tuple[np.ndarray, np.ndarray]:
        """(odometry rows that get a /robot/path message: one a second and the last; the rows of the path drawn,
        one every ``PATH_STEP_S``)."""
        o = self.scene.odometry
        if not len(o):
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        rel = o.t_ns - self.scene.lo_ns
        step = rel // int(PATH_STEP_S * 1e9)
        keep = np.flatnonzero(np.r_[True, step[1:] != step[:-1]])
        tick = rel // int(PATH_PERIOD_S * 1e9)
        rows = np.flatnonzero(np.r_[True, tick[1:] != tick[:-1]])
        return np.unique(np.r_[rows, len(o) - 1]), keep

    def _pedestrian_rows(self) -> list[tuple[int, list[tuple[int, int]]]]:
        """(t_ns, [(track index, row), ...]) per tracked instant."""
        tracks = self.scene.tracks
        if not tracks:
            return []
        t = np.concatenate([tr.t_ns for tr in tracks])
        which = np.concatenate([np.full(len(tr.t_ns), i) for i, tr in enumerate(tracks)])
        row = np.concatenate([np.arange(len(tr.t_ns)) for tr in tracks])
        order = np.lexsort((which, t))
        t, which, row = t[order], which[order], row[order]
        starts = np.flatnonzero(np.r_[True, t[1:] != t[:-1]])
        ends = np.r_[starts[1:], len(t)]
        return [(int(t[a]), list(zip(which[a:b].tolist(), row[a:b].tolist()))) for a, b in zip(starts, ends)]

    def _pedestrians(self, lo: int, hi: int, out: list[tuple[int, int, str, Any]]) -> None:
        if not self._ped_rows:
            return
        s, m, fm = self.scene, self.m, self.fm
        a, b = np.searchsorted(self._ped_times, [lo, hi], side="left")
        size = fm.Vector3(x=2 * PEDESTRIAN_RADIUS_M, y=2 * PEDESTRIAN_RADIUS_M, z=PEDESTRIAN_HEIGHT_M)
        lifetime, origin = m.lifetime(HOLD_S), m.pose((0.0, 0.0, 0.0))
        close_color, close_fill = m.color(INTERACTION_COLOR), m.color(INTERACTION_COLOR, 0.8)
        half, top = PEDESTRIAN_HEIGHT_M / 2, PEDESTRIAN_HEIGHT_M + 0.2
        for t, rows in self._ped_rows[a:b]:
            stamp = m.ts(t)
            entities = []
            for i, k in rows:
                tr = s.tracks[i]
                x, y = float(tr.xy[k, 0]), float(tr.xy[k, 1])
                color, fill, meta = self._track_style(tr)
                close = bool(tr.close[k])
                label = f"{tr.track_id} ({tr.distance[k]:.1f} m)" if close else str(tr.track_id)
                lines = []
                if s.trail_ns > 0 and k > 0:
                    pts = self._trail_points[tr.track_id]
                    lines = [
                        fm.LinePrimitive(
                            type=fm.LinePrimitiveLineType.LineStrip,
                            thickness=0.04,
                            pose=origin,
                            color=color,
                            points=[pts[j] for j in tr.trail_rows(k)],
                        )
                    ]
                entities.append(
                    fm.SceneEntity(
                        timestamp=stamp,
                        frame_id=ODOM_FRAME,
                        id=f"pedestrian/{tr.track_id}",
                        lifetime=lifetime,
                        cylinders=[
                            fm.CylinderPrimitive(
                                pose=m.pose((x, y, half)),
                                bottom_scale=1.0,
                                top_scale=1.0,
                                size=size,
                                color=close_fill if close else fill,
                            )
                        ],
                        texts=[
                            fm.TextPrimitive(
                                pose=m.pose((x, y, top)),
                                billboard=True,
                                font_size=14.0,
                                scale_invariant=True,
                                color=close_color if close else color,
                                text=label,
                            )
                        ],
                        lines=lines,
                        metadata=meta,
                    )
                )
            out.append((t, 5, "/pedestrians", fm.SceneUpdate(entities=entities)))
        near = s.nearest_pedestrian
        r = near.rows(lo, hi)
        for i in range(r.start, r.stop):
            out.append((int(near.t_ns[i]), 6, "/pedestrians/nearest", f'{{"distance_m":{_num(near["distance"][i])}}}'))

    def _track_style(self, tr: Any) -> tuple[Any, Any, list[Any]]:
        """(line and text colour, cylinder colour, metadata) of a track, and its trail points, built once."""
        style = self.__dict__.setdefault("_styles", {})
        if tr.track_id not in style:
            m, fm = self.m, self.fm
            rgb = track_color(tr.track_id)
            style[tr.track_id] = (
                m.color(rgb),
                m.color(rgb, 0.8),
                [fm.KeyValuePair(key="track_id", value=str(tr.track_id))],
            )
            self._trail_points[tr.track_id] = [fm.Point3(x=float(px), y=float(py), z=0.02) for px, py in tr.xy]
        return style[tr.track_id]

    def _ar(self, lo: int, hi: int, out: list[tuple[int, int, str, Any]]) -> None:
        s, m, fm = self.scene, self.m, self.fm
        ar = s.ar_detections
        for t, rows in s.ar_groups_in(lo, hi):
            entities = []
            for i in range(rows.start, rows.stop):
                tag = int(ar["tag_id"][i])
                xyz, q = ar["xyz"][i], ar["quat"][i]
                entities.append(
                    fm.SceneEntity(
                        timestamp=m.ts(t),
                        frame_id=s.base_frame,
                        id=f"ar/{tag}",
                        lifetime=m.lifetime(HOLD_S),
                        cubes=[
                            fm.CubePrimitive(
                                pose=m.pose(xyz, q),
                                size=fm.Vector3(x=TAG_SIZE_M[0], y=TAG_SIZE_M[1], z=TAG_SIZE_M[2]),
                                color=m.color((250, 120, 0)),
                            )
                        ],
                        texts=[m.text(xyz + np.array([0, 0, 0.25]), f"tag {tag}", (250, 120, 0))],
                    )
                )
            out.append((t, 7, "/ar/detections", fm.SceneUpdate(entities=entities)))

    def _cameras(self, lo: int, hi: int, out: list[tuple[int, int, str, Any]]) -> int:
        s, m, fm = self.scene, self.m, self.fm
        n = 0
        for cam in s.cameras:
            f = s.frames(cam)
            r = f.rows(lo, hi)
            frame_id = s.meta.cameras[cam].frame_id
            topic = f"/camera/{cam}/boxes"
            boxes = s.boxes(cam) if topic in self.channels else {}
            pano = f"/camera/{cam}/panorama/image" in self.channels
            pano_topic = f"/camera/{cam}/panorama/boxes"
            pano_boxes = s.panorama_boxes(cam) if pano_topic in self.channels else {}
            for i in range(r.start, r.stop):
                t = int(f.t_ns[i])
                idx = int(f["frame_index"][i])
                data = s.image(cam, idx)
                n += len(data)
                out.append(
                    (
                        t,
                        8,
                        f"/camera/{cam}/image",
                        fm.CompressedImage(timestamp=m.ts(t), frame_id=frame_id, data=data, format="jpeg"),
                    )
                )
                if topic in self.channels:
                    out.append((t, 9, topic, self._annotations(t, boxes.get(idx))))
                if pano:
                    image = s.panorama_image(cam, idx)
                    out.append(
                        (
                            t,
                            10,
                            f"/camera/{cam}/panorama/image",
                            fm.CompressedImage(timestamp=m.ts(t), frame_id=frame_id, data=image, format="jpeg"),
                        )
                    )
                    if pano_topic in self.channels:
                        out.append((t, 11, pano_topic, self._annotations(t, pano_boxes.get(idx))))
        self.image_bytes += n
        return n

    def _annotations(self, t: int, bx: Any) -> Any:
        """The ImageAnnotations of one frame's boxes (``bx``: :class:`~huron_data.viewers.scene.Boxes` or None)."""
        m, fm = self.m, self.fm
        points, texts = [], []
        if bx is not None:
            for (u0, v0, u1, v1), tid in zip(bx.xyxy, bx.track_ids):
                rgb = track_color(int(tid)) if tid >= 0 else (200, 200, 200)
                points.append(
                    fm.PointsAnnotation(
                        timestamp=m.ts(t),
                        type=fm.PointsAnnotationType.LineLoop,
                        thickness=2.0,
                        outline_color=m.color(rgb),
                        points=[fm.Point2(x=float(u), y=float(v)) for u, v in ((u0, v0), (u1, v0), (u1, v1), (u0, v1))],
                    )
                )
                texts.append(
                    fm.TextAnnotation(
                        timestamp=m.ts(t),
                        position=fm.Point2(x=float(u0), y=float(v0) - 2.0),
                        text=str(int(tid)) if tid >= 0 else "-",
                        font_size=14.0,
                        text_color=m.color(rgb),
                        background_color=m.color((0, 0, 0), 0.6),
                    )
                )
        return fm.ImageAnnotations(timestamp=m.ts(t), points=points, texts=texts)


def write_episode(
    scene: EpisodeScene, path: Path, *, compression: str = "none", progress: Callable[[float], None] | None = None
) -> dict[str, Any]:
    """Write ``scene`` as one MCAP at ``path``; returns the messages per topic and the image bytes copied."""
    fg = import_foxglove()
    writer = EpisodeWriter(fg, scene, Path(path), compression)
    try:
        writer.write(progress)
    finally:
        writer.close()
    return {"messages": dict(sorted(writer.messages.items())), "image_bytes": writer.image_bytes}


# --------------------------------------------------------------------------- layout


def foxglove_layout(
    cameras: list[str],
    *,
    tracks: bool = True,
    bumper: bool = True,
    base_frame: str = "base_link",
    aspects: dict[str, float] | None = None,
    panoramas: list[str] | tuple[str, ...] = (),
) -> str:
    """The layout JSON: cameras with their boxes on top (each as wide as its image's ``aspects`` W / H, then the
    ``panoramas`` of the dual-fisheye cameras, 2:1), the 3D scene (following the robot) and plots below."""
    import_foxglove()
    import foxglove.layouts as fl

    def panel(title: str, prefix: str, proportion: float) -> Any:
        return fl.SplitItem(
            content=fl.ImagePanel(
                title=title,
                config=fl.ImageConfig(
                    image_mode=fl.ImageModeConfig(
                        image_topic=f"{prefix}/image",
                        annotations={f"{prefix}/boxes": fl.ImageAnnotationSettings(visible=True)},
                    )
                ),
            ),
            proportion=proportion,
        )

    shares = aspects or {}
    images = [
        panel(cam, f"/camera/{cam}", round(float(shares.get(cam, 2.0 if cam == "spherical" else 1.0)), 3))
        for cam in cameras
    ]
    images += [panel(f"{cam} (panorama)", f"/camera/{cam}/panorama", 2.0) for cam in panoramas]
    topics: dict[str, Any] = {
        "/scan": fl.BaseRendererLaserScanTopicSettings(
            visible=True, point_size=3.0, color_mode="flat", flat_color="#00aaff"
        ),
        "/robot/path": fl.BaseRendererPosesTopicSettings(visible=True, type="line", line_width=0.05),
        **{
            t: fl.BaseRendererSceneUpdateTopicSettings(visible=True)
            for t in ("/pedestrians", "/ar/detections", "/ar/anchors", "/graph", "/chain")
        },
    }
    scene = fl.ThreeDeePanel(
        title="scene (odom)",
        config=fl.ThreeDeeConfig(
            follow_tf=base_frame,
            topics=topics,
            camera_state=fl.ThreeDeeCameraState(perspective=False, distance=25.0, phi=0.0, theta_offset=0.0),
        ),
    )
    series = [
        fl.PlotSeries(value="/robot/velocity.v", label="v [m/s]"),
        fl.PlotSeries(value="/robot/velocity.omega", label="omega [rad/s]"),
    ]
    plots = [fl.SplitItem(content=fl.PlotPanel(title="velocity", config=fl.PlotConfig(paths=series)))]
    if tracks:
        plots.append(
            fl.SplitItem(
                content=fl.PlotPanel(
                    title="nearest pedestrian [m]",
                    config=fl.PlotConfig(
                        paths=[fl.PlotSeries(value="/pedestrians/nearest.distance_m", label="nearest pedestrian [m]")]
                    ),
                )
            )
        )
    if bumper:
        plots.append(
            fl.SplitItem(
                content=fl.PlotPanel(
                    title="bumper",
                    config=fl.PlotConfig(
                        paths=[
                            fl.PlotSeries(value="/bumper.left", label="left"),
                            fl.PlotSeries(value="/bumper.right", label="right"),
                        ]
                    ),
                )
            )
        )
    bottom = fl.SplitContainer(
        direction="row",
        items=[
            fl.SplitItem(proportion=2, content=scene),
            fl.SplitItem(proportion=1, content=fl.SplitContainer(direction="column", items=plots)),
        ],
    )
    rows = [fl.SplitItem(proportion=2, content=fl.SplitContainer(direction="row", items=images))] if images else []
    rows.append(fl.SplitItem(proportion=3, content=bottom))
    return fl.Layout(content=fl.SplitContainer(direction="column", items=rows)).to_json()


# --------------------------------------------------------------------------- the export


def _source_key(ds: Dataset, episode: str) -> str:
    """What an episode's file is made from: its conversion, the processor tables it draws, the chain tables."""
    meta = ds.episode_meta(episode)
    parts: list[Any] = [meta.task_key]
    edir = ds.episode_dir(episode)
    for name in ("pedestrians", "detections", "graph_nodes", "graph_edges"):
        p = edir / f"{name}.parquet"
        parts.append([name, p.stat().st_size, p.stat().st_mtime_ns] if p.is_file() else [name, None])
    for name in ("chain_anchors", "chain_matches", "chain_pairs"):
        p = Path(ds.root) / "derived" / f"{name}.parquet"
        parts.append([name, p.stat().st_size, p.stat().st_mtime_ns] if p.is_file() else [name, None])
    return hashlib.sha256(json.dumps(parts).encode()).hexdigest()[:16]


def _check_output(out: Path, root: Path) -> dict[str, Any] | None:
    """The marker of an earlier foxglove export at ``out`` (None when new or empty); anything else is refused."""
    if out.resolve() == root.resolve() or root.resolve() in out.resolve().parents:
        raise UsageError(f"output {out} lies inside the dataset {root}; choose a directory outside it")
    if out.exists() and not out.is_dir():
        raise UsageError(f"output {out} exists and is not a directory; choose a new or empty directory")
    ours = (LOCK_FILE, WRITER_LOCK_FILE, STAGING_DIR)
    if not out.is_dir() or not [p for p in out.iterdir() if p.name not in ours and not is_leftover_temp(p.name)]:
        return None
    marker = out / MARKER
    try:
        previous = json.loads(marker.read_text()) if marker.is_file() else None
    except (OSError, ValueError) as err:
        raise UsageError(
            f"output {out}: {MARKER} is unreadable ({err}); remove {out} or choose another directory"
        ) from err
    if isinstance(previous, dict) and previous.get("format") == EXPORT.name:
        EXPORT.check(previous, marker)
        if previous.get("export_format") != EXPORT_FORMAT:
            raise UsageError(
                f"output {out} holds a {previous.get('export_format')!r} export, not {EXPORT_FORMAT}; "
                "choose another directory"
            )
        return previous
    entries = sorted(p.name for p in out.iterdir() if p.name not in ours and not is_leftover_temp(p.name))
    shown = ", ".join(entries[:5]) + (" ..." if len(entries) > 5 else "")
    raise UsageError(
        f"output {out} is not empty and not a huron-data export (no {MARKER}; holds {shown}); "
        "choose a new or empty directory"
    )


def _export_episode(
    root: str,
    episode: str,
    options: FoxgloveExportOptions,
    staging: str,
    final: str,
    progress: Callable[[float], None] | None = None,
) -> dict[str, Any]:
    """One task: write ``episode`` to ``staging``, make it durable, rename it to ``final``."""
    ds = Dataset(root)
    scene = EpisodeScene(
        ds,
        episode,
        start_s=options.start_s,
        end_s=options.end_s,
        chain=options.chain if _in_chain(ds, options.chain, episode) else None,
        size=options.images,
        trail_s=options.trail_s,
        panorama=options.panorama,
    )
    tmp, dst = Path(staging), Path(final)
    with _sdk_log_watch() as watch:

        def step(n: float) -> None:
            if watch.disk_full:  # the SDK goes on after a failed write: stop at the first
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(tmp))
            if progress is not None:
                progress(n)

        try:
            result = write_episode(scene, tmp, compression=options.compression, progress=step)
            fsync_file(tmp)
            commit_rename(tmp, dst)
            fsync_dir(dst.parent)
        except Exception as err:
            # the SDK's error says only "I/O error": its log, the error's causes or the disk tell whether it was full
            full = not isinstance(err, HuronError) and (
                watch.disk_full or caused_by_disk_full(err) or (isinstance(err, RuntimeError) and nearly_full(tmp))
            )
            written = tmp.stat().st_size if tmp.exists() else 0
            tmp.unlink(missing_ok=True)  # before the free space is measured
            if full:
                # the images are most of a file (about 1.3 times their bytes with the rest of the episode)
                images = int(1.3 * sum(int(scene.frames(c)["length"].sum()) for c in scene.cameras))
                what = f"episode {episode!r} of the foxglove export"
                raise disk_full_error(dst, max(written, images), what=what) from err
            if isinstance(err, OSError):
                raise ProcessingError(f"episode {episode!r}: writing {dst} failed: {err}") from err
            raise
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
    return {"file": dst.name, "bytes": dst.stat().st_size, **result, "warnings": scene.warnings}


class _SdkLogWatch(logging.Handler):
    """The foxglove SDK's log records while one episode is written: it logs every message it could not write
    (``error logging message: McapError(Io(Os { code: 28, kind: StorageFull, ... }))``, through Python's
    ``logging``) and raises only at the end, with "I/O error". A full disk is noted here, not printed (the export
    says it in one line); any other record goes on to the handlers it would have reached."""

    def __init__(self) -> None:
        super().__init__()
        self.disk_full = False

    def emit(self, record: logging.LogRecord) -> None:
        try:
            text = record.getMessage()
        except (TypeError, ValueError):  # a record whose arguments do not fit its format
            text = str(record.msg)
        if mentions_disk_full(text):
            self.disk_full = True
            return
        logging.getLogger().handle(record)  # where it would have propagated to ("foxglove" is a top logger)


@contextmanager
def _sdk_log_watch() -> Iterator[_SdkLogWatch]:
    logger = logging.getLogger("foxglove")
    watch = _SdkLogWatch()
    propagate, logger.propagate = logger.propagate, False
    logger.addHandler(watch)
    try:
        yield watch
    finally:
        logger.removeHandler(watch)
        logger.propagate = propagate


def _in_chain(ds: Dataset, chain: int | None, episode: str) -> bool:
    if chain is None:
        return False
    from huron_data.viewers.scene import chain_pair

    pr = chain_pair(ds, chain)
    return episode in (pr["current_episode_id"], pr["goal_episode_id"])


def equivalent_command(root: Path, options: FoxgloveExportOptions) -> str:
    """The ``huron-data export`` command line that makes the same export."""
    parts = ["huron-data", "export", str(root), "--format", EXPORT_FORMAT, "-o", str(options.out)]
    if options.episodes:
        parts += ["--episodes", ",".join(options.episodes)]
    for flag, value in (("--chain", options.chain), ("--start", options.start_s), ("--end", options.end_s)):
        if value is not None:
            parts += [flag, f"{value:g}"]
    if options.images == "small":
        parts.append("--small-images")
    if options.panorama:
        parts.append("--panorama")
    parts += [
        "--trail",
        f"{options.trail_s:g}",
        "--compression",
        options.compression,
        "--workers",
        str(options.workers),
    ]
    return " ".join(shlex.quote(p) for p in parts)


def _readme(root: Path, command: str, episodes: list[str]) -> str:
    return "\n".join(
        [
            "# Foxglove export of a huron-data dataset",
            "",
            f"Made by huron-data {__version__} from `{root.resolve()}` with",
            "",
            "```",
            command,
            "```",
            "",
            "- one MCAP per episode (`<episode>.mcap`), Foxglove well-known schemas (protobuf); scalars as JSON",
            f"- episodes: {', '.join(episodes)}",
            "- open a file in the Foxglove app (Open local file), then import `layout.json`"
            " (Layouts > Import from file)",
            "- topics and what they hold: docs/VIEW.md of huron-data",
            "",
        ]
    )


def run_export_foxglove(
    dataset: Any, options: FoxgloveExportOptions, *, executor: Executor | None = None, progress: bool = True
) -> FoxgloveExportReport:
    """Export the episodes of ``dataset`` (a path or a :class:`~huron_data.Dataset`) as Foxglove MCAPs into
    ``options.out``; see the module docstring. Usage errors come before anything is written."""
    started = time.perf_counter()
    import_foxglove()
    ds = dataset if isinstance(dataset, Dataset) else Dataset(dataset)
    root = Path(ds.root)
    out = check_output_dir(options.out)  # under a file, /proc or /sys, not writable: refused before any work
    if not ds.episode_ids:
        raise UsageError(f"dataset {root} has no complete episode; run `huron-data convert` first")
    episodes = check_episodes(ds, options.episodes or None)
    report = FoxgloveExportReport(dataset=root, out=out)
    weights, keys = {}, {}
    for eid in episodes:  # every usage error (window, chain, image size) before the output is touched
        chain = options.chain if _in_chain(ds, options.chain, eid) else None
        scene = EpisodeScene(
            ds,
            eid,
            start_s=options.start_s,
            end_s=options.end_s,
            chain=chain,
            size=options.images,
            trail_s=options.trail_s,
            panorama=options.panorama,
        )
        for cam in scene.cameras:
            scene.image_wh(cam)
        for cam in scene.panorama_cameras:
            scene.camera_model(cam)  # a model that cannot be built is a usage error before anything is written
        if not scene.has("pedestrians"):
            report.warnings.append(
                f"episode {eid!r} has no pedestrian tracks (run `huron-data pedestrians`); exported without them"
            )
        missing = panorama_warning(scene)
        if missing:
            report.warnings.append(missing)
        weights[eid] = max(1, sum(int(scene.frames(c)["length"].sum()) for c in scene.cameras))
        keys[eid] = {"options_key": options.episode_key, "source_key": _source_key(ds, eid)}
    if options.chain is not None and not any(_in_chain(ds, options.chain, e) for e in episodes):
        raise UsageError(f"chain {options.chain} pairs none of the exported episodes; add one of its episodes")
    previous = _check_output(out, root)
    with disk_full_as_error(out, what="the foxglove export"):
        out.mkdir(parents=True, exist_ok=True)
    with writer_lock(out, "export_foxglove", heal=False), disk_full_as_error(out, what="the foxglove export"):
        remove_leftover_temps(out)
        try:
            _export_into(ds, out, options, episodes, previous, weights, keys, report, executor, progress)
        except DiskFullError:
            remove_tree(out / STAGING_DIR)  # nothing half-written stays; the episodes the marker lists are whole
            raise
    report.seconds = time.perf_counter() - started
    report.summary["seconds"] = report.seconds
    return report


def _export_into(
    ds: Dataset,
    out: Path,
    options: FoxgloveExportOptions,
    episodes: list[str],
    previous: dict[str, Any] | None,
    weights: dict[str, int],
    keys: dict[str, dict[str, str]],
    report: FoxgloveExportReport,
    executor: Executor | None,
    progress: bool,
) -> None:
    """The writing part of the export, under the output's writer lock."""
    root = Path(ds.root)
    staging = out / STAGING_DIR
    remove_tree(staging)
    staging.mkdir()
    done_before: dict[str, Any] = previous.get("episodes", {}) if previous else {}
    command = equivalent_command(root, options)
    marker: dict[str, Any] = {
        **EXPORT.stamp(),
        "export_format": EXPORT_FORMAT,
        "status": "incomplete",
        "tool": {"name": "huron-data", "version": __version__},
        "created_ns": time.time_ns(),
        "source": {"dataset": str(root.resolve()), "episodes": episodes},
        "options": options.to_json(),
        "command": command,
        "layout": LAYOUT,
        "episodes": {},
    }
    todo = []
    for eid in episodes:
        prev = done_before.get(eid)
        path = out / f"{eid}.mcap"
        if (
            isinstance(prev, dict)
            and all(prev.get(k) == v for k, v in keys[eid].items())
            and path.is_file()
            and path.stat().st_size == prev.get("bytes")
        ):
            marker["episodes"][eid] = prev
            report.results.append(EpisodeResult(eid, "skipped", "already exported with these options", value=prev))
        else:
            todo.append(eid)
    write_json_atomic(out / MARKER, marker)
    tasks = [
        Task(
            e,
            _export_episode,
            (str(root), e, options, str(staging / f"{e}.mcap.{os.getpid()}.partial"), str(out / f"{e}.mcap")),
            weight=weights[e],
            reports_progress=True,
        )
        for e in todo
    ]
    with closing(
        run_tasks(
            tasks,
            executor or make_executor("local", options.workers),
            desc="export foxglove",
            unit="B",
            unit_scale=True,
            progress=progress,
        )
    ) as outcomes:
        for outcome in outcomes:
            if isinstance(outcome.error, DiskFullError):
                raise outcome.error  # one line; what finished is listed in the marker (incomplete) and kept
            if outcome.error is not None:
                report.results.append(EpisodeResult(outcome.key, "failed", str(outcome.error), outcome.seconds))
                continue
            value = outcome.value
            report.warnings.extend(value.pop("warnings", []))
            value.update(keys[outcome.key], seconds=outcome.seconds)
            marker["episodes"][outcome.key] = value
            write_json_atomic(out / MARKER, marker)  # a finished episode survives an interrupted run
            report.results.append(EpisodeResult(outcome.key, "done", seconds=outcome.seconds, value=value))
    for eid in set(done_before) - set(episodes):
        (out / f"{eid}.mcap").unlink(missing_ok=True)
    meta0 = ds.episode_meta(episodes[0])
    sizes = {
        c: (m.small_size if options.images == "small" and m.small_size else (m.width, m.height))
        for c, m in meta0.cameras.items()
    }
    layout = foxglove_layout(
        [c for c in meta0.cameras],
        tracks=any(ds.has_table("pedestrians", e) for e in episodes),
        bumper=any(ds.episode_meta(e).counts.rows("bumper") for e in episodes),
        base_frame=meta0.extrinsics.base_frame,
        aspects={c: w / h for c, (w, h) in sizes.items() if w and h},
        panoramas=[c for c, m in meta0.cameras.items() if options.panorama and m.model in PANORAMA_MODELS],
    )
    _write_text(out / LAYOUT, layout)
    _write_text(out / "README.md", _readme(root, command, episodes))
    remove_tree(staging)
    report.files = [out / f"{e}.mcap" for e in episodes if e in marker["episodes"]]
    report.summary = {"episodes": len(marker["episodes"]), "bytes": report.bytes, "image_bytes": report.image_bytes}
    if not report.failed:
        marker.update(status="complete", finished_ns=time.time_ns(), warnings=report.warnings)
        write_json_atomic(out / MARKER, marker)


def _write_text(path: Path, text: str) -> None:
    write_bytes_atomic(path, text.encode())


__all__ = [
    "EXPORT_FORMAT",
    "FoxgloveExportOptions",
    "FoxgloveExportReport",
    "JSON_SCHEMAS",
    "LAYOUT",
    "MARKER",
    "equivalent_command",
    "foxglove_layout",
    "run_export_foxglove",
    "write_episode",
]
