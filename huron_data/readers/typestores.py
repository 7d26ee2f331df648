"""Type stores for decoding: embedded definitions, then shipped ``.msg`` files, then rosbags' built-in stores.

ROS 1 and CDR messages need different stores (``std_msgs/Header`` has ``seq`` in ROS 1 only),
so a recording builds one :class:`TypeResolver` per message encoding it carries.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from functools import cache, lru_cache
from importlib import import_module
from pathlib import Path

from rosbags.typesys import Stores, TypesysError, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from huron_data.errors import ReaderError
from huron_data.resources import msg_dir

# rosbag2 metadata.yaml ``version`` -> the distro that wrote it, for bags without ``ros_distro``.
_DISTRO_BY_METADATA_VERSION = {
    1: Stores.ROS2_DASHING,
    2: Stores.ROS2_FOXY,
    3: Stores.ROS2_FOXY,
    4: Stores.ROS2_FOXY,
    5: Stores.ROS2_HUMBLE,
    6: Stores.ROS2_HUMBLE,
    7: Stores.ROS2_IRON,
    8: Stores.ROS2_JAZZY,
    9: Stores.ROS2_JAZZY,
}

IDL_SEPARATOR = "=" * 80 + "\n"


def ros2_store_for(distro: str | None, metadata_version: int | None) -> Stores:
    """The built-in store matching a ROS 2 distro name or rosbag2 metadata version (latest if unknown)."""
    if distro:
        try:
            return Stores(f"ros2_{distro.lower()}")
        except ValueError:
            pass
    if metadata_version in _DISTRO_BY_METADATA_VERSION:
        return _DISTRO_BY_METADATA_VERSION[metadata_version]
    return Stores.LATEST


def _msg_name_from_path(root: Path, path: Path) -> str | None:
    rel = path.relative_to(root).parts
    if len(rel) == 2:
        return f"{rel[0]}/msg/{path.stem}"
    if len(rel) == 3 and rel[1] == "msg":
        return f"{rel[0]}/msg/{path.stem}"
    return None


def load_msg_dirs(dirs: Iterable[Path]) -> dict[str, tuple]:
    """Type definitions from ``.msg`` files laid out as ``DIR/pkg/Type.msg`` (or ``DIR/pkg/msg/Type.msg``)."""
    typs: dict[str, tuple] = {}
    for root in dirs:
        root = Path(root)
        if not root.is_dir():
            raise ReaderError(
                f"message definition directory {root} does not exist; pass a directory laid out as DIR/pkg/Type.msg"
            )
        for path in sorted(root.rglob("*.msg")):
            name = _msg_name_from_path(root, path)
            if name is None:
                continue
            try:
                typs.update(get_types_from_msg(path.read_text(encoding="utf-8"), name))
            except (TypesysError, ValueError, OSError) as err:
                raise ReaderError(
                    f"message definition {path} ({name}) could not be parsed: {err}; fix or remove the file"
                ) from err
    return typs


def types_from_embedded(fmt: str, text: str, msgtype: str, where: str) -> dict[str, tuple]:
    """Types from an embedded definition: ``msg`` text (with ``MSG:`` dependency blocks) or ``idl``."""
    try:
        if fmt == "msg":
            return dict(get_types_from_msg(text, msgtype))
        if fmt == "idl":
            typs: dict[str, tuple] = {}
            if text.startswith(f"{IDL_SEPARATOR}IDL: "):
                for block in text.split(IDL_SEPARATOR)[1:]:
                    _, _, idl = block.partition("\n")
                    typs.update(get_types_from_idl(idl))
            else:
                typs.update(get_types_from_idl(text))
            return typs
    except (TypesysError, ValueError, KeyError, IndexError) as err:
        raise ReaderError(
            f"{where}: the embedded definition of {msgtype} could not be parsed ({parse_error_summary(err, text)})"
        ) from err
    return {}


def parse_error_summary(err: Exception, text: str) -> str:
    """A parser's error as one short line: rosbags quotes the whole definition and the rest of it from the
    failing position (dozens of lines); this keeps the line number and the text where parsing stopped."""
    lines = str(err).splitlines()
    at = next((i for i, ln in enumerate(lines) if ln.strip().isdigit()), None)
    if lines and lines[0].startswith("Could not parse") and at is not None:
        rest = next((ln.strip() for ln in lines[at + 1 :] if ln.strip()), "")
        found = text.find(rest) if rest else -1
        line = f"line {text.count(chr(10), 0, found) + 1}: " if found >= 0 else ""
        return f"syntax error at {line}{rest[:60]!r}"
    flat = " ".join(str(err).split())
    return flat if len(flat) <= 160 else flat[:157] + "..."


@dataclass
class TypeResolver:
    """One decoding store and where each message type's definition came from."""

    base: Stores
    extra_msg_dirs: Sequence[Path] = ()
    embedded: dict[str, tuple] = field(default_factory=dict)
    conflicts: list[str] = field(default_factory=list)
    _store: Typestore | None = None
    _sources: dict[str, str] = field(default_factory=dict)
    _combined: dict[str, tuple] = field(default_factory=dict)
    _needed: set[str] = field(default_factory=set)
    _msgtypes: set[str] = field(default_factory=set)
    _with_builtins: bool = False

    def add_embedded(self, typs: dict[str, tuple], where: str) -> None:
        for name, definition in typs.items():
            have = self.embedded.get(name)
            if have is None:
                self.embedded[name] = definition
            elif have != definition:
                self.conflicts.append(
                    f"{where}: {name} is defined twice with different fields; the first definition is used"
                )

    def build(self, msgtypes: Iterable[str]) -> None:
        """Merge built-in, shipped and embedded types (later ones win); register what ``msgtypes`` need.

        The built-in stores are merged in only when the shipped and embedded definitions leave a type undefined:
        importing a rosbags store module costs a fifth of a second, and a ROS 1 bag embeds every definition.
        """
        self._msgtypes = set(msgtypes)
        self._merge(with_builtins=False)
        if not all(_closure(t, self._combined, set()) for t in self._msgtypes):
            self._merge(with_builtins=True)

    def _merge(self, *, with_builtins: bool) -> None:
        combined: dict[str, tuple] = {}
        sources: dict[str, str] = {}
        layers: list[tuple[str, dict[str, tuple]]] = []
        if with_builtins:
            if self.base is not Stores.LATEST and self.base is not Stores.ROS1_NOETIC:
                layers.append(("typestore", builtin_fielddefs(Stores.LATEST)))
            layers.append(("typestore", builtin_fielddefs(self.base)))
        else:
            layers.append(("typestore", _time_fielddefs()))
        layers.append(("shipped", {**shipped_fielddefs(), **load_msg_dirs(self.extra_msg_dirs)}))
        layers.append(("embedded", self.embedded))
        for source, typs in layers:
            for name, definition in typs.items():
                combined[name] = definition
                sources[name] = source
        needed: set[str] = set()
        for msgtype in self._msgtypes:
            _closure(msgtype, combined, needed)
        self._needed = needed
        self._sources = sources
        self._combined = combined
        self._with_builtins = with_builtins

    @property
    def store(self) -> Typestore:
        """The decoding store, registered on first use (creating the message classes is the costly part)."""
        if self._store is None:
            store = get_typestore(Stores.EMPTY)
            try:
                store.register({k: self._combined[k] for k in sorted(self._needed) if k not in store.fielddefs})
            except (TypesysError, ValueError, KeyError) as err:
                raise ReaderError(f"message definitions could not be combined into one type store ({err})") from err
            self._store = store
        return self._store

    def source_of(self, msgtype: str, *, embedded: bool) -> str:
        """``embedded`` | ``shipped`` | ``typestore`` | ``unknown`` for a topic's message type."""
        if embedded:
            return "embedded"
        if not self._with_builtins and not _closure(msgtype, self._combined, set()):
            self._merge(with_builtins=True)  # a type the recording does not define: ask the built-in stores
        source = self._sources.get(msgtype)
        if source is None or not _closure(msgtype, self._combined, set()):
            return "unknown"
        return source


@cache
def _time_fielddefs() -> dict[str, tuple]:
    """``builtin_interfaces`` Time and Duration, which ROS 1's ``time`` and ``duration`` become: every store
    defines them alike, and they are all a ROS 1 bag's embedded definitions leave out."""
    typs: dict[str, tuple] = {}
    for name in ("Time", "Duration"):
        typs.update(get_types_from_msg("int32 sec\nuint32 nanosec\n", f"builtin_interfaces/msg/{name}"))
    return typs


@cache
def _builtin_fielddefs(store: Stores) -> dict[str, tuple]:
    # the stores' modules hold the field definitions; building a Typestore from
    # them would also create ~350 message classes, which costs half a second
    name = Stores.ROS2_KILTED if store is Stores.LATEST else store
    try:
        return dict(import_module(f"rosbags.typesys.stores.{name.value}").FIELDDEFS)
    except (ImportError, AttributeError):
        return dict(get_typestore(store).fielddefs)


def builtin_fielddefs(store: Stores) -> dict[str, tuple]:
    """Field definitions of a built-in rosbags store (cached; no message classes are created)."""
    return _builtin_fielddefs(store)


def _closure(msgtype: str, typs: dict[str, tuple], seen: set[str]) -> bool:
    """Add ``msgtype`` and every type it refers to into ``seen``; False if one of them is undefined."""
    if msgtype in seen:
        return True
    if msgtype not in typs:
        return False
    seen.add(msgtype)
    complete = True
    for _, desc in typs[msgtype][1]:
        for ref in _referenced(desc):
            complete = _closure(ref, typs, seen) and complete
    return complete


def _referenced(desc: tuple) -> list[str]:
    """Type names a field descriptor refers to (``(NAME, 'pkg/msg/T')`` possibly inside arrays)."""
    kind, rest = desc
    if getattr(kind, "name", "") == "NAME":
        return [rest]
    if getattr(kind, "name", "") in {"ARRAY", "SEQUENCE"}:
        return _referenced(rest[0])
    return []


@lru_cache(maxsize=1)
def _shipped_fielddefs() -> dict[str, tuple]:
    return load_msg_dirs([msg_dir()])


def shipped_fielddefs() -> dict[str, tuple]:
    """Field definitions of the shipped ``.msg`` files (``schemas/msg``), parsed once per process."""
    return dict(_shipped_fielddefs())


def shipped_typestore(store: Stores) -> Typestore:
    """rosbags' built-in ``store`` with the shipped ``.msg`` definitions (``schemas/msg``) registered, plus
    ``tf2_msgs/msg/TFMessage`` where the store lacks it (ROS 1). The one builder for writers of real bags: the
    synthetic world, the tests and the benchmarks."""
    ts = get_typestore(store)
    typs = shipped_fielddefs()
    if "tf2_msgs/msg/TFMessage" not in ts.types:
        typs.update(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    ts.register(typs)
    return ts
