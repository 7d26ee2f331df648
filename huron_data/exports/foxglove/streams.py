"""The bulk side of an episode's MCAP: its messages gathered a window at a time and put into log order
(:class:`Window`), and the pedestrian tracks as rows (:class:`TrackRows`), which :mod:`.writer` encodes column by
column (:mod:`huron_data.exports.foxglove_messages`)."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np

from huron_data.exports import foxglove_messages as fox
from huron_data.exports.foxglove_wire import rows, string
from huron_data.viewers.scene import EpisodeScene, track_color

WINDOW_S = 60.0
HOLD_S = 0.5
TRAIL_Z_M = 0.02


def json_numbers(values: np.ndarray) -> list[str]:
    """JSON numbers (null where not finite), as ``repr`` writes them: the scalar topics are formatted directly,
    not through json.dumps."""
    v = np.asarray(values, np.float64)
    out = list(map(repr, v.tolist()))
    for i in np.flatnonzero(~np.isfinite(v)).tolist():
        out[i] = "null"
    return out


def rgba_rows(rgb: np.ndarray, a: float = 1.0) -> np.ndarray:
    """Colours ``[n, 4]`` (0..1) from 0..255 ``rgb`` ``[n, 3]`` and alpha ``a``, as the SDK's ``Color`` was given."""
    return np.hstack([np.asarray(rgb, np.float64) / 255.0, np.full((len(rgb), 1), a)])


def rgba(rgb: tuple[int, int, int], a: float = 1.0) -> tuple[float, float, float, float]:
    """One colour (0..1) from 0..255 ``rgb`` and alpha ``a``."""
    return (rgb[0] / 255.0, rgb[1] / 255.0, rgb[2] / 255.0, a)


# the order of the streams at one instant (a camera's image before its boxes, every camera's images before the boxes)
STREAMS = (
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
BUMPER = [f'{{"left":{left},"right":{right}}}'.encode() for left in ("false", "true") for right in ("false", "true")]
HOLD_NS = int(round(HOLD_S * 1e9))


class Window:
    """The encoded messages of one window, put into log order: by time, then by stream (:data:`STREAMS`), then as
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
        self.streams.append(STREAMS.index(stream))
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


class TrackRows:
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


__all__ = [
    "BUMPER",
    "HOLD_NS",
    "STREAMS",
    "TRAIL_Z_M",
    "WINDOW_S",
    "TrackRows",
    "Window",
    "json_numbers",
    "rgba",
    "rgba_rows",
]
