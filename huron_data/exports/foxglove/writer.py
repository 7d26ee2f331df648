"""Writing one :class:`~huron_data.viewers.scene.EpisodeScene` as one MCAP file with Foxglove's well-known schemas.

The streams are encoded in bulk, a window at a time (:mod:`.streams`, :mod:`huron_data.exports.foxglove_messages`:
NumPy columns, no message objects), into the very bytes the SDK's encoder writes, and logged on raw SDK channels
that carry the SDK's own ``foxglove.*`` schemas; the one-off messages are the SDK's (:mod:`.static`); the SDK's
MCAP writer (Rust) writes the file. An image is a small head around its stored bytes, made as it is logged.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from huron_data.exports import foxglove_messages as fox
from huron_data.exports.foxglove.options import JSON_SCHEMAS, import_foxglove
from huron_data.exports.foxglove.static import Messages
from huron_data.exports.foxglove.streams import (
    BUMPER,
    HOLD_NS,
    WINDOW_S,
    TrackRows,
    Window,
    json_numbers,
    rgba,
    rgba_rows,
)
from huron_data.exports.foxglove_wire import rows, string
from huron_data.viewers.scene import INTERACTION_COLOR, ODOM_FRAME, Boxes, EpisodeScene, track_color

PATH_PERIOD_S = 1.0
PATH_STEP_S = 0.5
PEDESTRIAN_HEIGHT_M = 1.7
PEDESTRIAN_RADIUS_M = 0.25
TAG_SIZE_M = (0.2, 0.2, 0.01)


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
        self.m = Messages(fg)
        self.fm = fg.messages
        self.context = fg.Context()
        self.messages: dict[str, int] = {}
        self.image_bytes = 0
        self.channels: dict[str, Any] = {}
        self._open_channels(scene)
        self._tracks = TrackRows(scene) if scene.tracks else None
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

    def _open_channels(self, scene: EpisodeScene) -> None:
        """A channel for every topic the scene has messages for (cameras first, then the protobuf topics, then the
        JSON ones: the order the file lists them in)."""
        fg = self.fg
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
            window = Window()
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
        """The one-off messages, at the scene's start (:class:`~.static.Messages`)."""
        s, m, t0 = self.scene, self.m, self.scene.lo_ns
        if "/tf_static" in self.channels:
            self._log("/tf_static", t0, m.tf_static(s))
        if "/ar/anchors" in self.channels:
            self._log("/ar/anchors", t0, m.anchors(s))
        if "/graph" in self.channels and s.graph is not None:
            self._log("/graph", t0, m.graph(s, s.graph))
        if "/chain" in self.channels and s.chain is not None:
            self._log("/chain", t0, m.chain(s, s.chain))

    def _window(self, lo: int, hi: int, window: Window) -> None:
        s = self.scene
        o = s.odometry
        r = o.rows(lo, hi)
        if r.start < r.stop:
            t = o.t_ns[r]
            xyz = np.stack([o["x"][r], o["y"][r], o["z"][r]], axis=1)
            window.add("tf", "/tf", t, fox.frame_transforms(t, ODOM_FRAME, s.base_frame, xyz, o["quat"][r]))
            velocity = map('{{"v":{},"omega":{}}}'.format, json_numbers(o["v"][r]), json_numbers(o["omega"][r]))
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
            window.add("bumper", "/bumper", b.t_ns[r], [BUMPER[p] for p in pressed])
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

    def _path(self, lo: int, hi: int, window: Window) -> None:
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

    def _pedestrians(self, lo: int, hi: int, window: Window) -> None:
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
            fill = np.where(close[:, None], rgba(INTERACTION_COLOR, 0.8), rgba_rows(tr.rgb[i], 0.8))
            ink = np.where(close[:, None], rgba(INTERACTION_COLOR), rgba_rows(tr.rgb[i]))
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
                HOLD_NS,
                tr.metadata.take(i),
                fox.cylinder_primitive(
                    10,
                    np.column_stack([x, y, np.full(n, PEDESTRIAN_HEIGHT_M / 2)]),
                    (2 * PEDESTRIAN_RADIUS_M, 2 * PEDESTRIAN_RADIUS_M, PEDESTRIAN_HEIGHT_M),
                    fill,
                ),
                rows(fox.line_primitive(11, points, rgba_rows(tr.rgb[i])), n).only((k > 0) & (s.trail_ns > 0)),
                fox.text_primitive(13, np.column_stack([x, y, np.full(n, PEDESTRIAN_HEIGHT_M + 0.2)]), labels, ink),
            )
            starts = np.flatnonzero(np.r_[True, t[1:] != t[:-1]])
            window.add("pedestrians", "/pedestrians", t[starts], entities.spans(starts, np.r_[starts[1:], n]))
        near = s.nearest_pedestrian
        r = near.rows(lo, hi)
        if r.start < r.stop:
            distances = map('{{"distance_m":{}}}'.format, json_numbers(near["distance"][r]))
            window.add("nearest", "/pedestrians/nearest", near.t_ns[r], [d.encode() for d in distances])

    def _ar(self, lo: int, hi: int, window: Window) -> None:
        """/ar/detections: per AlvarMarkers message one update, per tag a cube and its id (base frame)."""
        s = self.scene
        groups = s.ar_groups_in(lo, hi)
        if not groups:
            return
        ar = s.ar_detections
        a, b = groups[0][1].start, groups[-1][1].stop  # the groups of a window are consecutive rows
        xyz, tags = ar["xyz"][a:b], ar["tag_id"][a:b].tolist()
        orange = rgba((250, 120, 0))
        entities = fox.scene_entities(
            ar.t_ns[a:b],
            s.base_frame,
            string(3, [f"ar/{tag}" for tag in tags]),
            HOLD_NS,
            fox.cube_primitive(8, xyz, ar["quat"][a:b], TAG_SIZE_M, orange),
            fox.text_primitive(13, xyz + np.array([0, 0, 0.25]), [f"tag {tag}" for tag in tags], orange),
        )
        starts = np.array([g.start - a for _, g in groups])
        stops = np.array([g.stop - a for _, g in groups])
        window.add("ar", "/ar/detections", np.array([t for t, _ in groups]), entities.spans(starts, stops))

    def _cameras(self, lo: int, hi: int, window: Window) -> None:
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

    def _image(self, window: Window, images: fox.CompressedImages, cam: str, frames: list[int], j: int) -> bytes:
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


__all__ = ["EpisodeWriter", "write_episode"]
