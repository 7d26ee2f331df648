"""``huron-data chain``: AR-tag trajectory chaining (anchors, matches, materialized pairs)."""

from __future__ import annotations

from typing import Any

import click

from cli.common import executor_options
from cli.options import build, stage_options
from huron_data.processors.chain.options import ChainOptions
from huron_data.runner import Executor


@click.command("chain")
@click.argument("dataset", type=click.Path(exists=True, file_okay=False))
@stage_options(ChainOptions)
@executor_options
@click.option("--no-progress", is_flag=True, help="Do not show a progress bar.")
def command(dataset: str, no_progress: bool, executor: Executor | None, **given: Any) -> None:
    """Chain trajectories of different episodes through AR tags (SACSoN appendix).

    Writes derived/chain_anchors.parquet, chain_matches.parquet and chain_pairs.parquet
    and records the options and a summary under derived.chains in the manifest.
    """
    from huron_data.processors.chain import run_chain

    report = run_chain(dataset, build(ChainOptions, given), executor=executor, progress=not no_progress)
    for warning in report.warnings:
        click.echo(f"huron-data: {warning}", err=True)
    report.raise_for_failures()
    for note in report.notes():
        click.echo(note, err=True)
    for line in report.lines():
        click.echo(line)
