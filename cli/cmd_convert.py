"""huron-data convert INPUT... -o DATASET"""

from __future__ import annotations

import sys
from typing import Any

import click

from cli.common import executor_options
from cli.options import build, say, stage_options
from huron_data.convert.options import ConvertOptions
from huron_data.runner import Executor

_STATUS = {"done": "converted", "skipped": "skipped"}


@click.command("convert")
@click.argument("inputs", nargs=-1, required=True)
@click.option(
    "-o", "--output", required=True, type=click.Path(file_okay=False), help="Dataset directory (created or resumed)."
)
@stage_options(ConvertOptions)
@executor_options
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
def command(inputs: tuple[str, ...], output: str, quiet: bool, executor: Executor | None, **given: Any) -> None:
    """Convert raw recordings (ROS 1 .bag, ROS 2 sqlite3/MCAP, MCAP) into a dataset, one episode per recording.

    Re-running skips episodes already converted from the same bytes; an
    interrupted run leaves no half episode.
    """
    from huron_data.convert import run_convert

    report = run_convert(output, build(ConvertOptions, given, inputs=inputs), executor=executor, progress=not quiet)
    for w in report.warnings:
        click.echo(f"note: {say(w)}", err=True)
    for r in report.results:
        if r.status == "failed":
            click.echo(f"FAILED  {r.episode_id}: {say(r.reason)}", err=True)
            continue
        extra = ""
        if r.status == "done":
            extra = f" ({r.seconds:.1f} s, {r.value['bytes'] / 1e6 / max(r.seconds, 1e-9):.1f} MB/s)"
        click.echo(f"{_STATUS[r.status]:<9} {r.episode_id}{extra}")
        for w in r.value.get("warnings", []):
            click.echo(f"  warning: {say(w)}", err=True)
    click.echo(f"{output}: {len(report.done)} converted, {len(report.skipped)} skipped, {len(report.failed)} failed")
    if not report.ok:
        sys.exit(1)
