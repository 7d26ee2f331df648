"""Bag writing for the synthetic recordings: ROS 1 (.bag, LZ4 chunks) or ROS 2 (mcap storage).

Message classes come from :func:`huron_data.readers.typestores.shipped_typestore` for the
target format (rosbags' store plus the shipped ``ca_msgs`` and ``ar_track_alvar_msgs``).
"""

from __future__ import annotations

from pathlib import Path
from types import TracebackType
from typing import Any

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.typesys import Stores
from rosbags.typesys.store import Typestore

from huron_data.errors import UsageError
from huron_data.readers.typestores import shipped_typestore
from huron_data.sim.options import BagFormat

# bag format -> the rosbags store its messages are serialised with
FORMATS: dict[BagFormat, Stores] = {BagFormat.ROS1: Stores.ROS1_NOETIC, BagFormat.ROS2_MCAP: Stores.ROS2_HUMBLE}


def typestore_for(fmt: str) -> Typestore:
    """The type store that writes (and reads) bags of format ``fmt``."""
    try:
        return shipped_typestore(FORMATS[BagFormat.parse(fmt)])
    except ValueError as err:
        raise UsageError(f"fmt {err}") from None


class BagWriter:
    """Writes one bag; ``add`` a topic, then ``write`` messages in log-time order."""

    def __init__(self, path: Path, fmt: str):
        self.fmt = fmt
        self.store = typestore_for(fmt)
        self.path = Path(path)
        self._writer: Any
        if fmt == "ros1":
            from rosbags.rosbag1 import Writer as Writer1

            self._writer = Writer1(self.path)
            self._writer.set_compression(Writer1.CompressionFormat.LZ4)
            self._serialize = self.store.serialize_ros1
        else:
            from rosbags.rosbag2 import StoragePlugin
            from rosbags.rosbag2 import Writer as Writer2

            self._writer = Writer2(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
            self._serialize = self.store.serialize_cdr
        self._conns: dict[str, Any] = {}
        self._types: dict[str, str] = {}
        self._seq: dict[str, int] = {}

    def __enter__(self) -> BagWriter:
        self._writer.open()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._writer.close()

    def add(self, topic: str, msgtype: str, latched: bool = False) -> None:
        """Declare ``topic`` with message type ``msgtype`` (``latched``: transient local / latching)."""
        if self.fmt == "ros1":
            conn = self._writer.add_connection(topic, msgtype, typestore=self.store, latching=1 if latched else None)
        else:
            qos: tuple[Qos, ...] = ()
            if latched:
                qos = (
                    Qos(
                        QosHistory.KEEP_LAST,
                        1,
                        QosReliability.RELIABLE,
                        QosDurability.TRANSIENT_LOCAL,
                        QosTime(0, 0),
                        QosTime(0, 0),
                        QosLiveliness.AUTOMATIC,
                        QosTime(0, 0),
                        False,
                    ),
                )
            conn = self._writer.add_connection(topic, msgtype, typestore=self.store, offered_qos_profiles=qos)
        self._conns[topic] = conn
        self._types[topic] = msgtype
        self._seq[topic] = 0

    def msg(self, msgtype: str) -> Any:
        """The message class of ``msgtype``."""
        return self.store.types[msgtype]

    def header(self, topic: str, stamp_ns: int, frame_id: str) -> Any:
        """A ``std_msgs/Header``; in ROS 1 its ``seq`` counts up per ``topic`` key."""
        header_cls = self.store.types["std_msgs/msg/Header"]
        stamp = self.time(stamp_ns)
        if self.fmt == "ros1":
            self._seq[topic] = self._seq.get(topic, 0) + 1
            return header_cls(seq=self._seq[topic], stamp=stamp, frame_id=frame_id)
        return header_cls(stamp=stamp, frame_id=frame_id)

    def time(self, stamp_ns: int) -> Any:
        """A ``builtin_interfaces/Time`` of ``stamp_ns``."""
        time_cls = self.store.types["builtin_interfaces/msg/Time"]
        return time_cls(sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000))

    def serialize(self, topic: str, message: Any) -> bytes | memoryview:
        """``message`` in the wire format of this bag, as the type declared for ``topic``."""
        return self._serialize(message, self._types[topic])

    def write(self, topic: str, t_ns: int, data: bytes | memoryview) -> None:
        """Write serialised ``data`` on ``topic`` at log time ``t_ns``."""
        self._writer.write(self._conns[topic], int(t_ns), data)
