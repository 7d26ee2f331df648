"""Shared click helpers for the sub-commands."""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Mapping
from functools import partial, wraps
from typing import TYPE_CHECKING, Any, TypeVar

import click

from huron_data.errors import UsageError

if TYPE_CHECKING:
    from huron_data.runner import Executor


def parse_key_values(pairs: Iterable[str] | None, option: str) -> dict[str, str]:
    """``KEY=VALUE`` strings into a dict; a malformed item names the option."""
    out = {}
    for item in pairs or ():
        if "=" not in item:
            raise UsageError(f"{option} expects KEY=VALUE, got {item!r}")
        key, value = item.split("=", 1)
        if not key:
            raise UsageError(f"{option} expects KEY=VALUE, got {item!r}")
        out[key.strip()] = value.strip()
    return out


workers_option = click.option(
    "--workers",
    "-j",
    type=click.IntRange(1, 256),
    default=1,
    show_default=True,
    help="Parallel worker processes of the local executor.",
)

detections_option = click.option(
    "--detections",
    type=click.Choice(["auto", "recorded", "image", "both"]),
    default="auto",
    show_default=True,
    help="Tag detections to use: recorded (the ar_detections topic), image (found by `huron-data tags`), both, "
    "or auto (image where `tags` processed the episode, else recorded).",
)

_EXECUTOR_PARAMS = ("executor", "ray_address", "task_cpus", "task_gpus", "max_retries")
_EXECUTOR_OPTIONS = (
    click.option(
        "--executor",
        type=click.Choice(["local", "ray"]),
        default="local",
        show_default=True,
        help="Where tasks run: local = this machine (--workers processes); ray = a Ray cluster (docs/CLUSTER.md).",
    ),
    click.option(
        "--ray-address",
        metavar="ADDR",
        default=None,
        help="Ray head HOST:PORT (or ray://HOST:10001) [default: $RAY_ADDRESS, else auto].",
    ),
    click.option(
        "--task-cpus",
        type=click.FloatRange(min=0.0, min_open=True),
        default=None,
        help="Ray: CPUs each task reserves [default: 1].",
    ),
    click.option(
        "--task-gpus", type=click.FloatRange(min=0.0), default=None, help="Ray: GPUs each task reserves [default: 0]."
    ),
    click.option(
        "--max-retries",
        type=click.IntRange(min=0),
        default=None,
        help="Ray: reruns of a task whose worker or node died [default: 3].",
    ),
)


def executor_options(command: Callable[..., Any]) -> Callable[..., Any]:
    """Add ``--executor``, ``--ray-address``, ``--task-cpus``, ``--task-gpus`` and ``--max-retries`` to a command;
    the command function gets them as one ``executor`` argument (:func:`build_executor`) to pass to its stage."""

    @wraps(command)
    def run(*args: Any, **kwargs: Any) -> Any:
        settings = {name: kwargs.pop(name) for name in _EXECUTOR_PARAMS}
        return command(*args, executor=build_executor(**settings), **kwargs)

    for option in reversed(_EXECUTOR_OPTIONS):
        run = option(run)
    return run


def build_executor(
    executor: str = "local",
    ray_address: str | None = None,
    task_cpus: float | None = None,
    task_gpus: float | None = None,
    max_retries: int | None = None,
) -> Executor | None:
    """The executor the flags ask for: None for ``local`` (the stage's own pool of ``--workers``), else a
    :class:`~huron_data.ray_executor.RayExecutor`. Ray settings with ``--executor local`` are an error."""
    ray_settings = {
        "--ray-address": ray_address,
        "--task-cpus": task_cpus,
        "--task-gpus": task_gpus,
        "--max-retries": max_retries,
    }
    if executor == "local":
        given = [flag for flag, value in ray_settings.items() if value is not None]
        if given:
            raise UsageError(f"{', '.join(given)} apply to --executor ray only; add --executor ray or drop them")
        return None
    from huron_data.runner import make_executor

    settings: dict[str, Any] = {
        "address": ray_address,
        "task_cpus": task_cpus,
        "task_gpus": task_gpus,
        "max_retries": max_retries,
    }
    return make_executor(executor, **{k: v for k, v in settings.items() if v is not None})


def flag_of(command: click.Command, flags: Mapping[str, str], option: str) -> str | None:
    """The command-line flag of a stage option: ``flags[option]``, else the click option of that name."""
    if option in flags:
        return flags[option]
    for param in command.params:
        if param.name == option and isinstance(param, click.Option):
            return max(param.opts, key=len)
    return None


# how library messages name options (in Python terms), and the same hint on the command line
Render = Callable[[str, "re.Match[str]"], str]
_HINTS: tuple[tuple[re.Pattern[str], Render], ...] = (
    (
        re.compile(r"\b([a-z_]+)=\{'([^']*)': '([^']*)'\}"),
        lambda flag, m: f"{flag} {m[2]}={m[3]}",
    ),  # topics={'r': '/t'}
    (re.compile(r"\b([a-z_]+)=\{'([^']*)': \((\w+), (\w+)\)\}"), lambda flag, m: f"{flag} {m[2]}={m[3]}x{m[4]}"),
    (re.compile(r"\b([a-z_]+)=True\b"), lambda flag, m: flag),  # recover=True
    (re.compile(r"\b([a-z_]+)=([A-Z][A-Z_]*)\b"), lambda flag, m: f"{flag} {m[2]}"),  # profile=FILE
)


def with_flags(message: str, command: click.Command, flags: Mapping[str, str]) -> str:
    """``message`` with the option hints of the library (``recover=True``, ``topics={'scan': '/b'}``,
    ``profile=FILE``) written as this command's flags (``--recover``, ``--topic scan=/b``, ``--profile FILE``)."""
    for pattern, render in _HINTS:
        message = pattern.sub(partial(_replace, render, command, flags), message)
    return message


def _replace(render: Render, command: click.Command, flags: Mapping[str, str], m: re.Match[str]) -> str:
    flag = flag_of(command, flags, m[1])
    return render(flag, m) if flag is not None else m[0]


F = TypeVar("F", bound=Callable[..., Any])


def scene_window_options(applies: str = "") -> Callable[[F], F]:
    """The options that choose what of an episode a viewer shows: ``--chain``, ``--start``/``--end``,
    ``--small-images``, ``--trail`` and ``--panorama`` (view and ``export --format foxglove``); ``applies``
    prefixes the help."""

    def h(text: str) -> str:
        return applies + text if applies else text[0].upper() + text[1:]

    def decorate(f: F) -> F:
        for opt in reversed(
            [
                click.option(
                    "--chain",
                    type=click.IntRange(min=0),
                    default=None,
                    metavar="ID",
                    help=h("also draw this chained pair (pair_id of derived/chain_pairs)."),
                ),
                click.option(
                    "--start",
                    "start_s",
                    type=click.FloatRange(min=0.0),
                    default=None,
                    metavar="S",
                    help=h("start this many seconds after the episode start."),
                ),
                click.option(
                    "--end",
                    "end_s",
                    type=click.FloatRange(min=0.0),
                    default=None,
                    metavar="S",
                    help=h("end this many seconds after the episode start."),
                ),
                click.option(
                    "--small-images",
                    is_flag=True,
                    help=h("the training-size image copies instead of the full-size ones."),
                ),
                click.option(
                    "--trail",
                    "trail_s",
                    type=click.FloatRange(min=0.0),
                    default=2.0,
                    show_default=True,
                    help=h("seconds of pedestrian trail to draw."),
                ),
                click.option(
                    "--panorama",
                    is_flag=True,
                    help=h(
                        "also show each dual-fisheye camera as a 2:1 equirectangular panorama, "
                        "its boxes mapped through the lens model."
                    ),
                ),
            ]
        ):
            f = opt(f)
        return f

    return decorate


def echo_stage_notes(report: Any) -> None:
    """A per-episode stage's warnings and how many episodes it skipped as already done (stderr); then one
    error naming the first failed episode, if any."""
    for warning in report.warnings:
        click.echo(f"huron-data: {warning}", err=True)
    already = [r for r in report.skipped if r.value]
    if already:
        click.echo(
            f"huron-data: {len(already)} episode(s) already processed with these options (use --force to redo)",
            err=True,
        )
    report.raise_for_failures()
