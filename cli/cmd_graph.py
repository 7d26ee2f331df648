"""``huron-data graph``: the topological graph of episodes (nodes at 0.5 fps, edges, AR association list)."""

from __future__ import annotations

from typing import Any

import click

from cli.common import executor_options
from cli.options import build, stage_options
from huron_data.processors.graph import GraphOptions
from huron_data.runner import Executor


@click.command("graph")
@click.argument("dataset", type=click.Path(exists=True, file_okay=False))
@stage_options(GraphOptions)
@executor_options
@click.option("--no-progress", is_flag=True, help="Do not show a progress bar.")
def command(dataset: str, no_progress: bool, executor: Executor | None, **given: Any) -> None:
    """Build the topological graph of each episode and store graph_nodes, graph_edges and graph_tags."""
    from huron_data.processors.graph import run_graph

    report = run_graph(dataset, build(GraphOptions, given), executor=executor, progress=not no_progress)
    for warning in report.warnings:
        click.echo(f"huron-data: {warning}", err=True)
    report.raise_for_failures()
    for note in report.notes():
        click.echo(note, err=True)
    for line in report.lines():
        click.echo(line)
