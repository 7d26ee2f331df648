"""Options declared once: each field of a stage's options dataclass says its default, its choices, its
command-line flag and its help in one place.

A field made with :func:`option` (or :func:`~huron_data.stage.how` for fields that
say how to run) carries an :class:`OptionSpec` in its metadata; the command line
builds its click options from those (``cli/options.py``), so a default, a choice
or a help text is never written twice. Fixed sets of values are :class:`Choice`
enums: the field's type says them once, a string given for one is turned into
the member on construction, and a value outside the set is an
:class:`~huron_data.stage.OptionError` that lists the choices::

    class Camera(Choice):
        SPHERICAL = "spherical"
        FISHEYE = "fisheye"

    @dataclass(frozen=True)
    class MyOptions(StageOptions):
        camera: Camera = option(Camera.SPHERICAL, help="Camera the detector runs on.")
        score: float | None = option(None, flag="--score", minimum=0.0, maximum=1.0,
                                     help="Score threshold.", default_help="per detector")

Nothing here imports click: the library declares, the command line renders.
"""

from __future__ import annotations

import dataclasses
import enum
import types
import typing
from collections.abc import Callable, Iterator, Mapping
from dataclasses import MISSING
from typing import Any, TypeVar

E = TypeVar("E", bound="Choice")


class Choice(str, enum.Enum):
    """A fixed set of string values (Python 3.10's ``StrEnum``): a member equals, prints, formats, compares and
    serialises as its value, and its ``repr`` is the value's, so messages read the same as with plain strings."""

    def __str__(self) -> str:
        return str(self.value)

    def __repr__(self) -> str:
        return repr(self.value)

    def __format__(self, spec: str) -> str:
        return format(str(self.value), spec)

    @classmethod
    def values(cls) -> tuple[str, ...]:
        return tuple(str(m.value) for m in cls)

    @classmethod
    def parse(cls: type[E], value: Any) -> E:
        """The member whose value is ``value`` (a member is returned as it is); :class:`ValueError` else."""
        if isinstance(value, cls):
            return value
        try:
            return cls(value)
        except ValueError:
            raise ValueError(f"must be one of {', '.join(cls.values())}, got {value!r}") from None


@dataclasses.dataclass(frozen=True)
class OptionSpec:
    """How a field appears on the command line (the default, type and choices come from the field itself).

    - ``flag``: the long flag (default ``--`` + the field name with ``_`` as ``-``); ``short`` an alias (``-j``);
    - ``help``: one sentence; ``default_help`` says a ``None`` default in words (``"the camera's frame rate"``);
    - ``minimum`` / ``maximum`` (``min_open`` / ``max_open``: exclusive) bound a number;
    - ``metavar``: the placeholder of the value;
    - ``multiple``: the flag repeats; ``parse`` turns what the command line gives (a string, or a tuple of
      strings when ``multiple``) into the field's value (``KEY=VALUE`` pairs into a mapping, ``A,B`` into a tuple);
    - ``flag_value`` with ``takes_no_value``: the flag takes no value and sets the field to ``flag_value``
      (``--small-images`` sets ``images="small"``); a ``bool`` field is such a flag already: one that defaults
      to False is set True by its flag, one that defaults to True is turned off by its ``--no-...`` flag
      (``average: bool = option(True, flag="--no-average", ...)``);
    - ``required``: the command line must give it (a Python caller may leave the default and get the class's
      own error from ``validate()``);
    - ``fills``: other fields the same flag sets: ``parse`` then returns a mapping of field to value for this
      field and those (``--tag-size 0.2 --tag-size 7=0.1`` gives ``tag_size`` and ``tag_sizes``), and a
      problem with any of them is reported under this flag;
    - ``cli``: False keeps the field off the command line (a Python-only setting).
    """

    flag: str | None = None
    short: str | None = None
    help: str = ""
    default_help: str | None = None
    minimum: float | None = None
    maximum: float | None = None
    min_open: bool = False
    max_open: bool = False
    metavar: str | None = None
    multiple: bool = False
    parse: Callable[[Any], Any] | None = None
    flag_value: Any = None
    takes_no_value: bool = False
    required: bool = False
    fills: tuple[str, ...] = ()
    cli: bool = True


_SPEC = "option"


def option(
    default: Any = MISSING,
    *,
    default_factory: Any = MISSING,
    identity: bool = True,
    **spec: Any,
) -> Any:
    """A dataclass field with its command-line declaration (:class:`OptionSpec` keywords). ``identity=False``
    marks a field that says how to run (left out of the options key); :func:`~huron_data.stage.how` is that."""
    metadata: dict[str, Any] = {"identity": identity}
    if spec:
        metadata[_SPEC] = OptionSpec(**spec)
    if default_factory is not MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


@dataclasses.dataclass(frozen=True)
class DeclaredOption:
    """One field of an options class as the command line sees it: its name, resolved type, default and spec."""

    name: str
    type: Any
    default: Any
    spec: OptionSpec

    @property
    def flag(self) -> str:
        return self.spec.flag or "--" + self.name.replace("_", "-")

    @property
    def optional(self) -> bool:
        """The field's type admits None."""
        return _unwrap_optional(self.type)[1]

    @property
    def base_type(self) -> Any:
        """The type without ``| None``."""
        return _unwrap_optional(self.type)[0]

    @property
    def choices(self) -> type[Choice] | None:
        base = self.base_type
        return base if isinstance(base, type) and issubclass(base, Choice) else None


def declared_options(cls: type) -> Iterator[DeclaredOption]:
    """The fields of options class ``cls`` that are on the command line, in declaration order."""
    hints = field_types(cls)
    for f in dataclasses.fields(cls):
        spec = f.metadata.get(_SPEC)
        if spec is None or not spec.cli:
            continue
        if f.default is not MISSING:
            default = f.default
        elif f.default_factory is not MISSING:
            default = f.default_factory()
        else:
            default = MISSING
        yield DeclaredOption(f.name, hints[f.name], default, spec)


def flag_of(cls: type, name: str) -> str | None:
    """The command-line flag declared for field ``name`` of ``cls`` (None when it is not on the command line)."""
    for declared in declared_options(cls):
        if declared.name == name:
            return declared.flag
    return None


_TYPES: dict[type, dict[str, Any]] = {}


def field_types(cls: type) -> dict[str, Any]:
    """The resolved annotations of a dataclass (``from __future__ import annotations`` leaves strings)."""
    if cls not in _TYPES:
        _TYPES[cls] = typing.get_type_hints(cls)
    return _TYPES[cls]


def _unwrap_optional(tp: Any) -> tuple[Any, bool]:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1 and len(typing.get_args(tp)) == 2:
            return args[0], True
    return tp, False


def _choice_fields(cls: type) -> list[tuple[str, type[Choice], bool]]:
    out = []
    for f in dataclasses.fields(cls):
        base, optional = _unwrap_optional(field_types(cls)[f.name])
        if isinstance(base, type) and issubclass(base, Choice):
            out.append((f.name, base, optional))
    return out


_CHOICES: dict[type, list[tuple[str, type[Choice], bool]]] = {}


def coerce_choices(options: Any, fail: Callable[[str, str], Any]) -> None:
    """Turn the strings given for :class:`Choice` fields of a frozen dataclass instance into members;
    ``fail(field, problem)`` for a value outside the set (it raises)."""
    cls = type(options)
    if cls not in _CHOICES:
        _CHOICES[cls] = _choice_fields(cls)
    for name, choice, optional in _CHOICES[cls]:
        value = getattr(options, name)
        if value is None and optional:
            continue
        try:
            member = choice.parse(value)
        except ValueError as err:
            fail(name, str(err))
        if member is not value:
            object.__setattr__(options, name, member)


def workers_field(default: int = 1) -> Any:
    """The ``workers`` field every stage has: parallel processes of the local executor (a how-field)."""
    return option(
        default,
        identity=False,
        short="-j",
        minimum=1,
        maximum=256,
        help="Parallel worker processes of the local executor.",
    )


def episodes_field(flag: str = "--episode") -> Any:
    """The ``episodes`` field of a per-episode stage: only these episodes (a how-field; default every complete
    one), given as a repeated ``flag``."""
    return option((), identity=False, flag=flag, multiple=True, help="Only these episodes (repeatable).")


def force_field() -> Any:
    """The ``force`` field of a per-episode stage: redo what was done with the same options (a how-field)."""
    return option(False, identity=False, help="Redo episodes already processed with the same options.")


def key_values(option: str) -> Callable[[tuple[str, ...]], dict[str, str]]:
    """A ``parse`` for a repeated ``KEY=VALUE`` flag: the pairs as a dict; a malformed item is a ValueError that
    names the flag (``option``)."""

    def parse(pairs: tuple[str, ...]) -> dict[str, str]:
        out = {}
        for item in pairs or ():
            key, sep, value = item.partition("=")
            if not sep or not key.strip():
                raise ValueError(f"{option} expects KEY=VALUE, got {item!r}")
            out[key.strip()] = value.strip()
        return out

    return parse


def comma_list(value: str | None) -> tuple[str, ...]:
    """A ``parse`` for ``A,B,C`` (empty items dropped; None or empty gives ``()``)."""
    return tuple(v.strip() for v in (value or "").split(",") if v.strip())


def declared_defaults(cls: type) -> Mapping[str, Any]:
    """The defaults of the declared fields of ``cls`` (for documentation and tests)."""
    return {d.name: d.default for d in declared_options(cls)}


__all__ = [
    "Choice",
    "DeclaredOption",
    "OptionSpec",
    "coerce_choices",
    "comma_list",
    "declared_defaults",
    "declared_options",
    "episodes_field",
    "field_types",
    "flag_of",
    "force_field",
    "key_values",
    "option",
    "workers_field",
]
