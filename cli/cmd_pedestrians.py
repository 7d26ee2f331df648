"""huron-data pedestrians DATASET"""

from __future__ import annotations

from typing import Any

import click

from cli.common import echo_stage_notes, executor_options
from cli.options import build, stage_options
from huron_data.processors.pedestrians.options import PedestriansOptions
from huron_data.runner import Executor


@click.command("pedestrians")
@click.argument("dataset", type=click.Path())
@stage_options(PedestriansOptions)
@executor_options
@click.option("--no-progress", is_flag=True, help="No progress bar.")
def command(dataset: str, no_progress: bool, executor: Executor | None, **given: Any) -> None:
    """Pedestrian tracks (the paper's Table IV metrics and interaction count) for every episode."""
    from huron_data.processors.pedestrians import run_pedestrians

    report = run_pedestrians(dataset, build(PedestriansOptions, given), executor=executor, progress=not no_progress)
    echo_stage_notes(report)
    for line in report.lines():
        click.echo(line)
