"""``huron-data simulate``: generate the SACSoN social force dataset (robot + pedestrian scenarios)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import click

from cli.common import executor_options
from cli.options import build, stage_options
from huron_data.options import declared_options
from huron_data.runner import Executor
from huron_data.sim.options import SimulateOptions
from huron_data.sim.social_force import SocialForceParams

F = TypeVar("F", bound=Callable[..., Any])


def pair_option(cls: type, name: str) -> Callable[[F], F]:
    """The click option of a declared ``tuple[float, float]`` field: the flag takes two numbers (LOW HIGH)."""
    (declared,) = (d for d in declared_options(cls) if d.name == name)
    return click.option(
        declared.flag, name, type=(float, float), default=declared.default, show_default=True, help=declared.spec.help
    )


@click.command("simulate")
@click.option("-o", "--output", "out_dir", required=True, type=click.Path(file_okay=False), help="Output directory.")
@stage_options(SimulateOptions, exclude=("shorten_range", "shorten_fraction", "batch_size", "workers"))
@pair_option(SimulateOptions, "shorten_range")
@stage_options(SimulateOptions, only=("shorten_fraction",))
@stage_options(SocialForceParams)
@stage_options(SimulateOptions, only=("batch_size", "workers"))
@executor_options
@click.option("--no-progress", is_flag=True, help="Do not show a progress bar.")
def command(out_dir: str, no_progress: bool, executor: Executor | None, **given: Any) -> None:
    """Simulate robot-pedestrian scenarios with the social force model (SACSoN appendix).

    Writes OUT/social_force.parquet, OUT/social_force.json and OUT/social_force_examples.png.
    """
    from huron_data.sim.simulate import run_simulate

    force = build(SocialForceParams, given)
    options = build(SimulateOptions, given, force=force)
    for line in run_simulate(out_dir, options, executor=executor, progress=not no_progress).lines():
        click.echo(line)
