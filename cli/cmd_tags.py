"""``huron-data tags DATASET``: fiducial tags found in a camera's stored images (``tag_detections``)."""

from __future__ import annotations

from typing import Any

import click

from cli.common import echo_stage_notes, executor_options
from cli.options import build, stage_options
from huron_data.processors.tags.options import TagsOptions
from huron_data.runner import Executor


@click.command("tags")
@click.argument("dataset", type=click.Path(exists=True, file_okay=False))
@stage_options(TagsOptions)
@executor_options
@click.option("--no-progress", is_flag=True, help="No progress bar.")
def command(dataset: str, no_progress: bool, executor: Executor | None, **given: Any) -> None:
    """Find fiducial tags in the images of one camera and pose them (for `chain` and `graph`)."""
    from huron_data.processors.tags import run_tags

    report = run_tags(dataset, build(TagsOptions, given), executor=executor, progress=not no_progress)
    echo_stage_notes(report)
    for line in report.lines():
        click.echo(line)
