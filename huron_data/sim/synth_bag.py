"""Bag writing for the synthetic recordings: ROS 1 (.bag, LZ4 chunks) or ROS 2 (mcap storage).

Message classes come from the rosbags type store of the target format, extended with
the shipped ``ca_msgs`` and ``ar_track_alvar_msgs`` definitions (``schemas/msg``).
"""

from __future__ import annotations

from pathlib import Path

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

from huron_data.errors import UsageError
from huron_data.resources import msg_dir

FORMATS = ("ros1", "ros2-mcap")
_CUSTOM = ("ca_msgs/msg/Bumper", "ar_track_alvar_msgs/msg/AlvarMarker", "ar_track_alvar_msgs/msg/AlvarMarkers")


def typestore_for(fmt: str):
    """The type store for ``fmt`` with the shipped custom message definitions registered."""
    if fmt not in FORMATS:
        raise UsageError(f"--format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    store = get_typestore(Stores.ROS1_NOETIC if fmt == "ros1" else Stores.ROS2_HUMBLE)
    types = {}
    for name in _CUSTOM:
        pkg, _, typ = name.split("/")
        path = msg_dir() / pkg / f"{typ}.msg"
        if not path.is_file():
            raise UsageError(f"message definition {path} is missing; reinstall huron-data (schemas/msg ships it)")
        types.update(get_types_from_msg(path.read_text(), name))
    if "tf2_msgs/msg/TFMessage" not in store.types:  # the ROS 1 store lacks tf2_msgs
        types.update(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    store.register(types)
    return store


class BagWriter:
    """Writes one bag; ``add`` a topic, then ``write`` messages in log-time order."""

    def __init__(self, path: Path, fmt: str):
        self.fmt = fmt
        self.store = typestore_for(fmt)
        self.path = Path(path)
        if fmt == "ros1":
            from rosbags.rosbag1 import Writer

            self._writer = Writer(self.path)
            self._writer.set_compression(Writer.CompressionFormat.LZ4)
            self._serialize = self.store.serialize_ros1
        else:
            from rosbags.rosbag2 import StoragePlugin, Writer

            self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
            self._serialize = self.store.serialize_cdr
        self._conns = {}
        self._types = {}
        self._seq = {}

    def __enter__(self):
        self._writer.open()
        return self

    def __exit__(self, *exc):
        self._writer.close()
        return False

    def add(self, topic: str, msgtype: str, latched: bool = False) -> None:
        if self.fmt == "ros1":
            conn = self._writer.add_connection(topic, msgtype, typestore=self.store, latching=1 if latched else None)
        else:
            qos = ()
            if latched:
                qos = (Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
                           QosTime(0, 0), QosTime(0, 0), QosLiveliness.AUTOMATIC, QosTime(0, 0), False),)
            conn = self._writer.add_connection(topic, msgtype, typestore=self.store, offered_qos_profiles=qos)
        self._conns[topic] = conn
        self._types[topic] = msgtype
        self._seq[topic] = 0

    def msg(self, msgtype: str):
        return self.store.types[msgtype]

    def header(self, topic: str, stamp_ns: int, frame_id: str):
        Header = self.store.types["std_msgs/msg/Header"]
        Time = self.store.types["builtin_interfaces/msg/Time"]
        stamp = Time(sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000))
        if self.fmt == "ros1":
            self._seq[topic] = self._seq.get(topic, 0) + 1
            return Header(seq=self._seq[topic], stamp=stamp, frame_id=frame_id)
        return Header(stamp=stamp, frame_id=frame_id)

    def time(self, stamp_ns: int):
        Time = self.store.types["builtin_interfaces/msg/Time"]
        return Time(sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000))

    def serialize(self, topic: str, message) -> bytes:
        return self._serialize(message, self._types[topic])

    def write(self, topic: str, t_ns: int, data: bytes) -> None:
        self._writer.write(self._conns[topic], int(t_ns), data)
