"""Shared click helpers for the sub-commands."""

from __future__ import annotations

from collections.abc import Callable
from functools import wraps
from typing import TYPE_CHECKING, Any, TypeVar

import click

from cli.options import say
from huron_data.errors import UsageError

if TYPE_CHECKING:
    from huron_data.runner import Executor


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


F = TypeVar("F", bound=Callable[..., Any])


def echo_stage_notes(report: Any) -> None:
    """A per-episode stage's warnings and how many episodes it skipped as already done (stderr); then one
    error naming the first failed episode, if any."""
    for warning in report.warnings:
        click.echo(f"huron-data: {say(warning)}", err=True)
    already = [r for r in report.skipped if r.value]
    if already:
        click.echo(
            f"huron-data: {len(already)} episode(s) already processed with these options (use --force to redo)",
            err=True,
        )
    report.raise_for_failures()
