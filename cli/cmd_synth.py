"""``huron-data synth``: write synthetic HuRoN-like bags with exact ground truth."""

from __future__ import annotations

from typing import Any

import click

from cli.common import executor_options
from cli.options import build, stage_options
from huron_data.runner import Executor
from huron_data.sim.options import SynthOptions


@click.command("synth")
@click.option(
    "-o",
    "--out",
    "out_dir",
    required=True,
    type=click.Path(file_okay=False),
    help="Output directory (created); episodes already there are never overwritten.",
)
@stage_options(SynthOptions)
@executor_options
@click.option("--no-progress", is_flag=True, help="Hide the progress bar.")
def command(out_dir: str, no_progress: bool, executor: Executor | None, **given: Any) -> None:
    """Synthesize EPISODES recordings of a HuRoN-like world (cameras, LiDAR, odometry, bumper, AR tags).

    Ground truth (robot and pedestrian poses, tag poses and family, T_world_odom) lies beside each
    bag in OUT/episode_XXX.truth/; see docs/SYNTH.md.
    """
    from huron_data.sim.synth import run_synth

    report = run_synth(out_dir, build(SynthOptions, given), executor=executor, progress=not no_progress)
    for line in report.lines():
        click.echo(line)
    report.raise_for_failures()
