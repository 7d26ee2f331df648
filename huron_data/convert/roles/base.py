"""The role-writer API: what one role's messages become in an episode.

A :class:`RoleWriter` is made per episode for a role the recording has (its
:class:`~huron_data.readers.RoleBinding`), gets that role's messages in time order
(:meth:`RoleWriter.add`), and at the end writes out what it collected
(:meth:`RoleWriter.finish`): its declared table's rows, counted in the episode's
``counts.tables``, and whatever else it adds to the :class:`EpisodeParts` (camera
metadata, frame streams, warnings). A recording that has decoded values instead of
serialized messages (an episode dataset's steps, :mod:`huron_data.readers.values`) hands
them to :meth:`RoleWriter.add_value`: the value a writer would decode a message into.
Writers are registered by role name in :data:`huron_data.convert.roles.registry.ROLE_WRITERS`;
a new role is one module with one writer class and one line there (or
:func:`register_role_writer`).

::

    class NotesWriter(RoleWriter):
        table = "notes"                      # a declared table (schemas/tables or register_table_spec)

        def add(self, msg: Message) -> int | None:
            self.rows.append({"t_ns": msg.t_ns, "text": self.decode(msg).data})
            return None                      # no header stamp to check for order
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

from huron_data.convert.frames import FrameStream
from huron_data.errors import ConvertError
from huron_data.format.extrinsics import TransformTree
from huron_data.format.meta import CameraMeta, Counts
from huron_data.format.tables import TableWriter
from huron_data.readers.profile import Profile, RoleBinding
from huron_data.readers.recording import Message, Recording

if TYPE_CHECKING:
    from huron_data.convert.options import ConvertOptions
    from huron_data.readers.values import Value

BASE_FRAME = "base_link"


def stamp_ns(header: Any) -> int:
    """A ``std_msgs/Header`` stamp in nanoseconds (ROS 1 ``nsec`` or ROS 2 ``nanosec``)."""
    stamp = header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(getattr(stamp, "nanosec", getattr(stamp, "nsec", 0)))


@dataclass
class EpisodeContext:
    """What the writers of one episode share while its messages are read."""

    episode_id: str
    staging: Path  # the episode directory being written
    recording: Recording
    profile: Profile
    options: ConvertOptions
    static_edges: list[dict[str, Any]] = field(default_factory=list)  # from /tf_static, as they are read
    _threads: ThreadPoolExecutor | None = None

    def threads(self) -> ThreadPoolExecutor:
        """A small thread pool for work that releases the GIL (image resizing), shut down with the episode."""
        if self._threads is None:
            self._threads = ThreadPoolExecutor(max_workers=2, thread_name_prefix="small-copies")
        return self._threads

    def close_threads(self, cancel: bool = False) -> None:
        if self._threads is not None:
            self._threads.shutdown(wait=True, cancel_futures=cancel)
            self._threads = None


@dataclass
class EpisodeParts:
    """What the writers contribute to the episode when they finish (the driver turns it into ``EpisodeMeta``)."""

    transforms: TransformTree  # the episode's extrinsics, settled before any writer finishes
    counts: Counts = field(default_factory=Counts)
    cameras: dict[str, CameraMeta] = field(default_factory=dict)
    camera_info: dict[str, dict[str, Any]] = field(default_factory=dict)  # camera -> its recorded CameraInfo
    frames: dict[str, FrameStream] = field(default_factory=dict)
    checksums: dict[str, str] = field(default_factory=dict)  # relative path -> xxh3-128 of files written here
    warnings: list[str] = field(default_factory=list)

    @property
    def tables(self) -> list[str]:
        """The stream tables written (every table a writer declared, even with no rows)."""
        return list(self.counts.tables)


class RoleWriter(ABC):
    """Writes one role of one episode. ``table`` names the declared table it fills (None: no table)."""

    table: ClassVar[str | None] = None

    def __init__(self, ctx: EpisodeContext, binding: RoleBinding) -> None:
        self.ctx = ctx
        self.binding = binding
        self._rows = TableWriter(ctx.staging / f"{self.table}.parquet", self.table) if self.table else None

    @property
    def role(self) -> str:
        return self.binding.role

    @property
    def rows(self) -> TableWriter:
        """The writer of :attr:`table` (``rows.append({column: value})``)."""
        if self._rows is None:
            raise TypeError(f"{type(self).__name__} declares no table")
        return self._rows

    def decode(self, msg: Message) -> Any:
        """The message as a rosbags dataclass."""
        return self.ctx.recording.deserialize(msg)

    def identity(self, msg: Message) -> int:
        """What makes two messages at the same log time duplicates (default: equal bytes)."""
        return hash(bytes(msg.rawdata))

    @abstractmethod
    def add(self, msg: Message) -> int | None:
        """Handle one message; return its header stamp (ns) to have stamps that go backwards counted, else None."""

    def add_value(self, t_ns: int, value: Value) -> int | None:
        """Handle one decoded value logged at ``t_ns`` (:mod:`huron_data.readers.values`), as :meth:`add` does a
        message; the writers of the roles an episode dataset fills take them (odometry, cameras, actions)."""
        raise ConvertError(
            f"{self.binding.topic}: role {self.role} takes messages, not {type(value).__name__} values; "
            "bind it to a topic of a recording"
        )

    def finish(self, parts: EpisodeParts) -> None:
        """Write out what was collected and add it to ``parts`` (by default: close the table, count its rows)."""
        if self._rows is not None and self.table is not None:
            parts.counts.tables[self.table] = self._rows.close()

    def abort(self) -> None:
        """Stop after an error (the staging directory is removed by the caller)."""
        if self._rows is not None:
            self._rows.abort()


__all__ = ["BASE_FRAME", "EpisodeContext", "EpisodeParts", "RoleWriter", "stamp_ns"]
