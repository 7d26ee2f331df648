"""Click options built from the options classes' declarations (:mod:`huron_data.options`).

A command lists the options classes it takes; :func:`stage_options` adds one click
option per declared field, named after the field (so an
:class:`~huron_data.stage.OptionError` naming a field finds its flag), and
:func:`build` makes the options object back from what click parsed::

    @click.command("pedestrians")
    @click.argument("dataset")
    @stage_options(PedestriansOptions)
    def command(dataset, **given):
        options = build(PedestriansOptions, given)

Defaults, choices, bounds and help are the class's: a command never repeats them.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import MISSING
from pathlib import Path
from typing import Any, TypeVar

import click

from huron_data.errors import UsageError
from huron_data.options import DeclaredOption, declared_options

F = TypeVar("F", bound=Callable[..., Any])


class DeclaredClickOption(click.Option):
    """A click option made from a declaration; ``fills`` names the other fields it sets (:func:`flag_for`)."""

    def __init__(self, *args: Any, fills: tuple[str, ...] = (), **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.fills = fills


def click_option(declared: DeclaredOption, help_prefix: str = "") -> Callable[[F], F]:
    """The click option of one declared field."""
    spec = declared.spec
    names = [declared.flag, *([spec.short] if spec.short else []), declared.name]
    kwargs: dict[str, Any] = {"help": _help(declared, help_prefix), "cls": DeclaredClickOption, "fills": spec.fills}
    base = declared.base_type
    default = declared.default
    if spec.takes_no_value:
        kwargs.update(is_flag=True, flag_value=spec.flag_value, default=_plain(default))
    elif base is bool and not spec.multiple:
        if default is True:  # a switch that is on unless the flag turns it off
            if not declared.flag.startswith("--no-"):
                raise ValueError(f"{declared.name}: a bool option that defaults to True needs a --no-... flag")
            kwargs.update(is_flag=True, flag_value=False, default=True)
        else:
            kwargs.update(is_flag=True, default=False)
    else:
        kwargs["type"] = _click_type(declared)
        if spec.multiple:
            kwargs["multiple"] = True
            kwargs["default"] = ()
        else:
            # a parsed value (``A,B``, ``WxH``) has no command-line spelling of its default: None keeps the class's
            kwargs["default"] = None if default is MISSING or spec.parse is not None else _plain(default)
            # a default that reads better in words than as its value (1/3 as "0.3333") says so in the help's place
            shown = spec.default_help if spec.default_help and kwargs["default"] is not None else True
            kwargs["show_default"] = shown if kwargs["default"] is not None else False
        if spec.metavar:
            kwargs["metavar"] = spec.metavar
        if default is MISSING or spec.required:
            kwargs["required"] = True
    return click.option(*names, **kwargs)


def _plain(value: Any) -> Any:
    """A default as click shows it: a Choice as its value, a Path as its string."""
    if isinstance(value, Path):
        return str(value)
    value_attr = getattr(value, "value", None)
    return value_attr if isinstance(value, str) and value_attr is not None else value


def _click_type(declared: DeclaredOption) -> Any:
    spec = declared.spec
    choices = declared.choices
    if choices is not None:
        return click.Choice(list(choices.values()))
    if spec.parse is not None:
        return click.STRING
    base = declared.base_type
    if base is int:
        if spec.minimum is None and spec.maximum is None:
            return click.INT
        return click.IntRange(_int(spec.minimum), _int(spec.maximum), min_open=spec.min_open, max_open=spec.max_open)
    if base is float:
        if spec.minimum is None and spec.maximum is None:
            return click.FLOAT
        return click.FloatRange(spec.minimum, spec.maximum, min_open=spec.min_open, max_open=spec.max_open)
    return click.STRING


def _int(bound: float | None) -> int | None:
    return None if bound is None else int(bound)


def _help(declared: DeclaredOption, prefix: str) -> str:
    text = declared.spec.help
    if prefix:  # "gnm: " + "image size", but "foxglove: " + "MCAP chunk compression"
        text = prefix + (text if text[:2].isupper() else text[:1].lower() + text[1:])
    if declared.spec.default_help and (declared.default is None or declared.spec.parse is not None):
        text += f" [default: {declared.spec.default_help}]"
    return text


def stage_options(
    *classes: type,
    only: Iterable[str] | None = None,
    exclude: Iterable[str] = (),
    help_prefix: str | Callable[[str], str] = "",
) -> Callable[[F], F]:
    """Add the declared options of ``classes`` to a command (``only`` / ``exclude`` pick fields by name; a field
    two classes share is added once, as the first declares it); the command gets each as a keyword named after
    the field. ``help_prefix`` starts each help text, or gives it per field name (``"gnm: "``)."""
    wanted = set(only) if only is not None else None
    dropped = set(exclude)
    chosen: list[DeclaredOption] = []
    seen: set[str] = set()
    for cls in classes:
        for declared in declared_options(cls):
            if declared.name in seen or declared.name in dropped:
                continue
            if wanted is not None and declared.name not in wanted:
                continue
            seen.add(declared.name)
            chosen.append(declared)

    def decorate(f: F) -> F:
        for declared in reversed(chosen):
            prefix = help_prefix(declared.name) if callable(help_prefix) else help_prefix
            f = click_option(declared, prefix)(f)
        return f

    return decorate


def build(cls: type[Any], given: dict[str, Any], **fixed: Any) -> Any:
    """``cls`` from the parsed values of its declared options, which are taken out of ``given`` (what is left are
    the command's own parameters); a value the command line left unset (None, or an empty repetition) keeps the
    class default; ``fixed`` sets other fields."""
    values: dict[str, Any] = {}
    for declared in declared_options(cls):
        if declared.name not in given or declared.name in fixed:
            continue
        value = given.pop(declared.name)
        if value is None or (declared.spec.multiple and value == ()):
            continue
        if declared.spec.parse is not None:
            try:
                value = declared.spec.parse(value)
            except ValueError as err:
                raise UsageError(str(err)) from err
            if declared.spec.fills:  # one flag, several fields
                values.update((k, v) for k, v in value.items() if k not in fixed)
                continue
        elif declared.spec.multiple:
            value = tuple(value)
        values[declared.name] = value
    return cls(**values, **fixed)


def _param_of(command: click.Command | None, name: str) -> click.Parameter | None:
    """The parameter of ``command`` that sets field ``name`` (its own, or one it ``fills``)."""
    for param in command.params if command is not None else ():
        if param.name == name or name in getattr(param, "fills", ()):
            return param
    return None


def flag_for(command: click.Command, name: str) -> str:
    """How the command line names parameter ``name`` of ``command`` in an error: its flags (``-o/--output``, as
    click's own messages say it), an argument's metavar, else the name itself."""
    param = _param_of(command, name)
    if isinstance(param, click.Option):
        return "/".join(sorted(param.opts, key=len))
    return param.human_readable_name if param is not None else name


def say(text: str, command: click.Command | None = None) -> str:
    """A library message as the command line says it: each option hint of a
    :class:`~huron_data.errors.Message` (``pass recover=True``) written with ``command``'s flag (``pass
    --recover``; default: the command being run); a hint to a field the command has no flag for keeps its Python
    form, and plain text stays as it is."""
    from huron_data.errors import Message

    if not isinstance(text, Message):
        return str(text)
    if command is None:
        ctx = click.get_current_context(silent=True)
        command = ctx.command if ctx is not None else None

    def long_flag(name: str) -> str | None:  # a hint reads "pass --recover", not "pass -r/--recover"
        param = _param_of(command, name)
        return max(param.opts, key=len) if isinstance(param, click.Option) else None

    return text.render(long_flag)


def defaults_of(command: click.Command) -> Mapping[str, Any]:
    """What each parameter of ``command`` defaults to (for tests that check the command and the class agree)."""
    return {p.name: p.default for p in command.params if p.name}


__all__ = ["DeclaredClickOption", "build", "click_option", "defaults_of", "flag_for", "say", "stage_options"]
