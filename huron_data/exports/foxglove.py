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

The messages are not built one by one as SDK objects (that cost ten times the copy of the images): a minute of
each stream at a time is encoded in bulk, NumPy column by column (:mod:`.foxglove_messages` over
:mod:`.foxglove_wire`), into the very bytes the SDK's encoder writes, and logged on raw SDK channels that carry the
SDK's own ``foxglove.*`` schemas; an image is a small head around its stored bytes, made as it is logged.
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
from functools import partial
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from huron_data import __version__
from huron_data.errors import DiskFullError, HuronError, ProcessingError, UsageError
from huron_data.exports import foxglove_messages as fox
from huron_data.exports.foxglove_wire import rows, string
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
    Boxes,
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
WINDOW_S = 60.0
PATH_PERIOD_S = 1.0
PATH_STEP_S = 0.5
HOLD_S = 0.5
PEDESTRIAN_HEIGHT_M = 1.7
PEDESTRIAN_RADIUS_M = 0.25
TAG_SIZE_M = (0.2, 0.2, 0.01)
TRAIL_Z_M = 0.02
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


def _json_numbers(values: np.ndarray) -> list[str]:
    """JSON numbers (null where not finite), as ``repr`` writes them: the scalar topics are formatted directly,
    not through json.dumps."""
    v = np.asarray(values, np.float64)
    out = list(map(repr, v.tolist()))
    for i in np.flatnonzero(~np.isfinite(v)).tolist():
        out[i] = "null"
    return out


def _rgba(rgb: np.ndarray, a: float = 1.0) -> np.ndarray:
    """Colours ``[n, 4]`` (0..1) from 0..255 ``rgb`` ``[n, 3]`` and alpha ``a``, as the SDK's ``Color`` was given."""
    return np.hstack([np.asarray(rgb, np.float64) / 255.0, np.full((len(rgb), 1), a)])


def _color(rgb: tuple[int, int, int], a: float = 1.0) -> tuple[float, float, float, float]:
    """One colour (0..1) from 0..255 ``rgb`` and alpha ``a``."""
    return (rgb[0] / 255.0, rgb[1] / 255.0, rgb[2] / 255.0, a)


class _Messages:
    """Builders of the one-off Foxglove messages of an episode (the SDK's message classes, imported once; the SDK
    encodes them): the extrinsics, the anchors, the graph and the chain, one message each."""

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


# the order of the streams at one instant (a camera's image before its boxes, every camera's images before the boxes)
_STREAMS = (
    "tf",
    "velocity",
    "path",
    "scan",
    "bumper",
    "pedestrians",
    "nearest",
    "ar",
    "image",
    "boxes",
    "panorama",
    "panorama_boxes",
)
_BUMPER = [f'{{"left":{left},"right":{right}}}'.encode() for left in ("false", "true") for right in ("false", "true")]
_HOLD_NS = int(round(HOLD_S * 1e9))


class _Window:
    """The encoded messages of one window, put into log order: by time, then by stream (:data:`_STREAMS`), then as
    they were added (a stream's rows in order, the cameras in order); so the order does not depend on how long the
    windows are. Images are made as they are logged (:meth:`add_built`), so a window holds one at a time."""

    def __init__(self) -> None:
        self.t_ns: list[np.ndarray] = []
        self.streams: list[int] = []
        self.topics: list[str] = []
        self.payloads: list[bytes | None] = []
        self.builders: dict[int, tuple[Callable[[int], bytes], int]] = {}
        self.counts: dict[str, int] = {}
        self.image_bytes = 0

    def add(self, stream: str, topic: str, t_ns: np.ndarray, payloads: list[bytes]) -> None:
        """Messages ``payloads`` of ``topic`` at ``t_ns`` (one each), from ``stream``."""
        self._add(stream, topic, t_ns)
        self.payloads.extend(payloads)

    def add_built(self, stream: str, topic: str, t_ns: np.ndarray, build: Callable[[int], bytes]) -> None:
        """Messages of ``topic`` at ``t_ns``, message ``j`` made by ``build(j)`` when its turn comes."""
        first = len(self.payloads)
        self._add(stream, topic, t_ns)
        self.payloads.extend([None] * len(t_ns))
        self.builders.update({first + j: (build, j) for j in range(len(t_ns))})

    def _add(self, stream: str, topic: str, t_ns: np.ndarray) -> None:
        self.t_ns.append(np.asarray(t_ns, np.int64))
        self.streams.append(_STREAMS.index(stream))
        self.topics.extend([topic] * len(t_ns))
        self.counts[topic] = self.counts.get(topic, 0) + len(t_ns)

    def ordered(self) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log time, payload) in log order."""
        if not self.t_ns:
            return
        t = np.concatenate(self.t_ns)
        stream = np.repeat(self.streams, [len(x) for x in self.t_ns])
        order = np.lexsort((stream, t)).tolist()  # a stable sort: ties keep the order they were added in
        times, topics, payloads, builders = t.tolist(), self.topics, self.payloads, self.builders
        for i in order:
            payload = payloads[i]
            if payload is None:
                build, j = builders[i]
                payload = build(j)
            yield topics[i], times[i], payload


class _TrackRows:
    """A scene's pedestrian tracks as rows: every track's rows one after the other (``xy``, ``distance``, ...),
    ``at`` them in the order ``/pedestrians`` draws them (by time, then track); with what all of a track's
    entities share (id, metadata) encoded once per track, and every row's trail point once."""

    def __init__(self, scene: EpisodeScene):
        tracks = scene.tracks
        sizes = np.array([len(tr.t_ns) for tr in tracks], np.int64)
        track = np.repeat(np.arange(len(tracks)), sizes)
        self.first = np.concatenate([[0], np.cumsum(sizes)[:-1]])  # the row of each track's first
        t = np.concatenate([tr.t_ns for tr in tracks])
        self.at = np.lexsort((track, t))
        self.t_ns, self.track = t[self.at], track[self.at]
        self.xy = np.concatenate([tr.xy for tr in tracks]).reshape(-1, 2)
        self.distance = np.concatenate([tr.distance for tr in tracks])
        self.close = np.concatenate([tr.close for tr in tracks]).astype(bool)
        self.trail_start = np.concatenate([tr.trail_start for tr in tracks])
        self.stride = np.array([tr.trail_stride for tr in tracks], np.int64)
        self.names = [str(tr.track_id) for tr in tracks]
        self.rgb = np.array([track_color(tr.track_id) for tr in tracks], np.float64).reshape(-1, 3)
        self.ids = string(3, [f"pedestrian/{name}" for name in self.names])
        self.metadata = rows(fox.key_values(6, "track_id", self.names), len(tracks))
        # the trail points ordered by track, row % stride, row: a trail (rows k - m * stride ... k of one track)
        # is then one run of them, cut from one buffer
        k = np.arange(len(track)) - self.first[track]
        order = np.lexsort((k, k % self.stride[track], track))
        self.point_at = np.empty(len(order), np.int64)
        self.point_at[order] = np.arange(len(order))
        self.points = fox.point_entries(np.column_stack([self.xy, np.full(len(self.xy), TRAIL_Z_M)])[order]).pack()


class EpisodeWriter:
    """Writes one :class:`EpisodeScene` into one MCAP file; ``messages`` counts what went to each topic.

    The streams are encoded in bulk, a window at a time (:mod:`.foxglove_messages`: NumPy columns, no message
    objects), and logged as bytes on raw SDK channels that carry the SDK's own ``foxglove.*`` schemas; the SDK's
    MCAP writer writes the file. The one-off messages (extrinsics, anchors, graph, chain) are built with the SDK's
    message classes and encoded by the SDK."""

    PROTOBUF: ClassVar[dict[str, str]] = {
        "/scan": "LaserScan",
        "/tf": "FrameTransforms",
        "/tf_static": "FrameTransforms",
        "/robot/path": "PosesInFrame",
        "/pedestrians": "SceneUpdate",
        "/ar/detections": "SceneUpdate",
        "/ar/anchors": "SceneUpdate",
        "/graph": "SceneUpdate",
        "/chain": "SceneUpdate",
    }

    def __init__(self, fg: Any, scene: EpisodeScene, path: Path, compression: str):
        from foxglove.mcap import MCAPCompression, MCAPWriteOptions

        self.fg = fg
        self.scene = scene
        self.m = _Messages(fg)
        self.fm = fg.messages
        self.context = fg.Context()
        self.messages: dict[str, int] = {}
        self.image_bytes = 0
        self.channels: dict[str, Any] = {}
        boxes = scene.has("detections") or scene.has("pedestrians")
        for cam in scene.cameras:
            if len(scene.frames(cam)):
                self._channel(f"/camera/{cam}/image", "CompressedImage")
                if boxes:
                    self._channel(f"/camera/{cam}/boxes", "ImageAnnotations")
        for cam in scene.panorama_cameras:
            self._channel(f"/camera/{cam}/panorama/image", "CompressedImage")
            if boxes:
                self._channel(f"/camera/{cam}/panorama/boxes", "ImageAnnotations")
        present = {
            "/scan": len(scene.scan),
            "/tf": len(scene.odometry),
            "/tf_static": len(scene.sensor_frames),
            "/robot/path": len(scene.odometry),
            "/pedestrians": len(scene.tracks),
            "/ar/detections": len(scene.ar_detections),
            "/ar/anchors": len(scene.anchors),
            "/graph": scene.graph is not None and len(scene.graph["node"]),
            "/chain": scene.chain is not None,
        }
        for topic, name in self.PROTOBUF.items():
            if present[topic]:
                self._channel(topic, name)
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
                    context=self.context,
                )
        self._tracks = _TrackRows(scene) if scene.tracks else None
        self._path_rows, self._path_keep = self._path_samples()
        o, keep = scene.odometry, self._path_keep
        # the path so far: the poses drawn are encoded once, and a message takes the first n of them as they are
        self._path_poses = fox.pose_entries(
            3, np.stack([o["x"][keep], o["y"][keep], o["z"][keep]], axis=1), fox.planar_quat(o["yaw"][keep])
        )
        # opened last, once everything it needs is built, so a failure above leaves no open writer
        comp = {"none": None, "lz4": MCAPCompression.Lz4, "zstd": MCAPCompression.Zstd}[compression]
        self.writer = fg.open_mcap(
            str(path),
            allow_overwrite=True,
            context=self.context,
            writer_options=MCAPWriteOptions(compression=comp, chunk_size=4 << 20, profile=""),
        )

    def _channel(self, topic: str, schema: str) -> None:
        """A raw protobuf channel with the schema of ``foxglove.<schema>`` that the SDK's typed channels carry."""
        self.channels[topic] = self.fg.Channel(
            topic, schema=fox.schema(schema), message_encoding="protobuf", context=self.context
        )

    def close(self) -> None:
        self.writer.close()
        for ch in self.channels.values():
            ch.close()

    # ---------------------------------------------------------------- writing
    def write(self, progress: Callable[[float], None] | None = None) -> None:
        self._static()
        # the native log that foxglove.Channel.log calls once it has checked that it was given bytes: those checks
        # are about half of what logging a small message costs (foxglove-sdk 0.30)
        logs = {topic: ch.base.log for topic, ch in self.channels.items()}
        for lo, hi in self.scene.windows(WINDOW_S):
            window = _Window()
            self._window(lo, hi, window)
            for topic, t, payload in window.ordered():
                logs[topic](payload, t, None)
            for topic, n in window.counts.items():
                self.messages[topic] = self.messages.get(topic, 0) + n
            self.image_bytes += window.image_bytes
            if progress is not None and window.image_bytes:
                progress(window.image_bytes)

    def _log(self, topic: str, t_ns: int, msg: Any) -> None:
        """Log one SDK message object (the one-off messages), encoded by the SDK."""
        self.channels[topic].log(msg.encode(), log_time=int(t_ns))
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

    def _window(self, lo: int, hi: int, window: _Window) -> None:
        s = self.scene
        o = s.odometry
        r = o.rows(lo, hi)
        if r.start < r.stop:
            t = o.t_ns[r]
            xyz = np.stack([o["x"][r], o["y"][r], o["z"][r]], axis=1)
            window.add("tf", "/tf", t, fox.frame_transforms(t, ODOM_FRAME, s.base_frame, xyz, o["quat"][r]))
            velocity = map('{{"v":{},"omega":{}}}'.format, _json_numbers(o["v"][r]), _json_numbers(o["omega"][r]))
            window.add("velocity", "/robot/velocity", t, [v.encode() for v in velocity])
        self._path(lo, hi, window)
        sc = s.scan
        r = sc.rows(lo, hi)
        if r.start < r.stop:
            t = sc.t_ns[r]
            scans = fox.laser_scans(
                t, s.laser_frame or s.base_frame, sc["angle_min"][r], sc["angle_increment"][r], sc["ranges"][r]
            )
            window.add("scan", "/scan", t, scans)
        b = s.bumper
        r = b.rows(lo, hi)
        if r.start < r.stop:
            pressed = (2 * b["left"][r].astype(np.int64) + b["right"][r]).tolist()
            window.add("bumper", "/bumper", b.t_ns[r], [_BUMPER[p] for p in pressed])
        self._pedestrians(lo, hi, window)
        self._ar(lo, hi, window)
        self._cameras(lo, hi, window)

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

    def _path(self, lo: int, hi: int, window: _Window) -> None:
        """/robot/path: the poses drawn up to a row, then the row's own pose."""
        o = self.scene.odometry
        at = self._path_rows[(o.t_ns[self._path_rows] >= lo) & (o.t_ns[self._path_rows] < hi)]
        if not len(at):
            return
        t = o.t_ns[at]
        drawn = np.searchsorted(self._path_keep, at, side="left").tolist()
        here = fox.pose_entries(
            3, np.stack([o["x"][at], o["y"][at], o["z"][at]], axis=1), fox.planar_quat(o["yaw"][at])
        ).tolist()
        heads = fox.poses_in_frame_heads(t, ODOM_FRAME)
        poses = self._path_poses
        window.add("path", "/robot/path", t, [b"".join((h, poses.head(n), p)) for h, n, p in zip(heads, drawn, here)])

    def _pedestrians(self, lo: int, hi: int, window: _Window) -> None:
        """/pedestrians: per tracked instant one update, per track a cylinder, its id (with the distance when
        close) and its trail; /pedestrians/nearest."""
        s, tr = self.scene, self._tracks
        if tr is None:
            return
        a, b = np.searchsorted(tr.t_ns, [lo, hi], side="left")
        if a < b:
            t, i, g = tr.t_ns[a:b], tr.track[a:b], tr.at[a:b]
            n, k = len(t), g - tr.first[i]
            x, y, close = tr.xy[g, 0], tr.xy[g, 1], tr.close[g]
            fill = np.where(close[:, None], _color(INTERACTION_COLOR, 0.8), _rgba(tr.rgb[i], 0.8))
            ink = np.where(close[:, None], _color(INTERACTION_COLOR), _rgba(tr.rgb[i]))
            names = [tr.names[j] for j in i.tolist()]
            labels = [
                f"{name} ({d:.1f} m)" if c else name
                for name, d, c in zip(names, tr.distance[g].tolist(), close.tolist())
            ]
            # the trail ending at row k: rows k - m * stride back to the trail's start, oldest first
            stride = tr.stride[i]
            oldest = g - (k - tr.trail_start[g]) // stride * stride
            points = tr.points.runs(tr.point_at[oldest], tr.point_at[g] + 1)
            entities = fox.scene_entities(
                t,
                ODOM_FRAME,
                tr.ids.take(i),
                _HOLD_NS,
                tr.metadata.take(i),
                fox.cylinder_primitive(
                    10,
                    np.column_stack([x, y, np.full(n, PEDESTRIAN_HEIGHT_M / 2)]),
                    (2 * PEDESTRIAN_RADIUS_M, 2 * PEDESTRIAN_RADIUS_M, PEDESTRIAN_HEIGHT_M),
                    fill,
                ),
                rows(fox.line_primitive(11, points, _rgba(tr.rgb[i])), n).only((k > 0) & (s.trail_ns > 0)),
                fox.text_primitive(13, np.column_stack([x, y, np.full(n, PEDESTRIAN_HEIGHT_M + 0.2)]), labels, ink),
            )
            starts = np.flatnonzero(np.r_[True, t[1:] != t[:-1]])
            window.add("pedestrians", "/pedestrians", t[starts], entities.spans(starts, np.r_[starts[1:], n]))
        near = s.nearest_pedestrian
        r = near.rows(lo, hi)
        if r.start < r.stop:
            distances = map('{{"distance_m":{}}}'.format, _json_numbers(near["distance"][r]))
            window.add("nearest", "/pedestrians/nearest", near.t_ns[r], [d.encode() for d in distances])

    def _ar(self, lo: int, hi: int, window: _Window) -> None:
        """/ar/detections: per AlvarMarkers message one update, per tag a cube and its id (base frame)."""
        s = self.scene
        groups = s.ar_groups_in(lo, hi)
        if not groups:
            return
        ar = s.ar_detections
        a, b = groups[0][1].start, groups[-1][1].stop  # the groups of a window are consecutive rows
        xyz, tags = ar["xyz"][a:b], ar["tag_id"][a:b].tolist()
        orange = _color((250, 120, 0))
        entities = fox.scene_entities(
            ar.t_ns[a:b],
            s.base_frame,
            string(3, [f"ar/{tag}" for tag in tags]),
            _HOLD_NS,
            fox.cube_primitive(8, xyz, ar["quat"][a:b], TAG_SIZE_M, orange),
            fox.text_primitive(13, xyz + np.array([0, 0, 0.25]), [f"tag {tag}" for tag in tags], orange),
        )
        starts = np.array([g.start - a for _, g in groups])
        stops = np.array([g.stop - a for _, g in groups])
        window.add("ar", "/ar/detections", np.array([t for t, _ in groups]), entities.spans(starts, stops))

    def _cameras(self, lo: int, hi: int, window: _Window) -> None:
        """Per camera its images (the stored bytes) and boxes; with ``panorama`` the panorama and its boxes."""
        s = self.scene
        for cam in s.cameras:
            f = s.frames(cam)
            r = f.rows(lo, hi)
            if r.start == r.stop:
                continue
            frame_id = s.meta.cameras[cam].frame_id
            t, frames = f.t_ns[r], f["frame_index"][r].tolist()
            images = fox.CompressedImages(t, frame_id, "jpeg")
            window.add_built("image", f"/camera/{cam}/image", t, partial(self._image, window, images, cam, frames))
            topic = f"/camera/{cam}/boxes"
            if topic in self.channels:
                window.add("boxes", topic, t, _annotations(t, frames, s.boxes(cam)))
            if f"/camera/{cam}/panorama/image" in self.channels:
                panoramas = fox.CompressedImages(t, frame_id, "jpeg")
                window.add_built(
                    "panorama", f"/camera/{cam}/panorama/image", t, partial(self._panorama, panoramas, cam, frames)
                )
                topic = f"/camera/{cam}/panorama/boxes"
                if topic in self.channels:
                    window.add("panorama_boxes", topic, t, _annotations(t, frames, s.panorama_boxes(cam)))

    def _image(self, window: _Window, images: fox.CompressedImages, cam: str, frames: list[int], j: int) -> bytes:
        data = self.scene.image(cam, frames[j])
        window.image_bytes += len(data)
        return images.message(j, data)

    def _panorama(self, panoramas: fox.CompressedImages, cam: str, frames: list[int], j: int) -> bytes:
        return panoramas.message(j, self.scene.panorama_image(cam, frames[j]))


def _annotations(t_ns: np.ndarray, frames: list[int], boxes: dict[int, Boxes]) -> list[bytes]:
    """The ImageAnnotations of frames ``frames`` at ``t_ns`` from their ``boxes``: an outline and the track id
    (``-`` for none) in the track's colour (grey for none)."""
    have = [(p, boxes[i]) for p, i in enumerate(frames) if i in boxes]
    frame_of_box = np.concatenate([np.full(len(bx.track_ids), p) for p, bx in have] or [np.zeros(0, np.int64)])
    xyxy = np.concatenate([bx.xyxy for _, bx in have] or [np.zeros((0, 4))]).reshape(-1, 4)
    track_ids = np.concatenate([bx.track_ids for _, bx in have] or [np.zeros(0, np.int64)]).tolist()
    labels = [str(int(tid)) if tid >= 0 else "-" for tid in track_ids]
    rgb = np.array([track_color(int(tid)) if tid >= 0 else (200, 200, 200) for tid in track_ids], np.float64)
    return fox.image_annotations(t_ns, frame_of_box.astype(np.int64), xyxy, labels, rgb.reshape(-1, 3))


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
