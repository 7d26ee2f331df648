"""huron-data export DATASET --format gnm -o OUT"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import click
from click.core import ParameterSource

from cli.common import executor_options
from cli.options import build, flag_for, say, stage_options
from huron_data.errors import UsageError
from huron_data.exports import FORMATS, get_exporter
from huron_data.format.paths import check_output_dir
from huron_data.options import declared_options

if TYPE_CHECKING:
    from huron_data.exports.target import ExportReport
    from huron_data.runner import Executor

# each format's options class: every field it declares is a flag of the command, once
OPTIONS = {fmt: get_exporter(fmt)[1] for fmt in FORMATS}
TAKEN_BY = {
    d.name: [fmt for fmt, cls in OPTIONS.items() if any(e.name == d.name for e in declared_options(cls))]
    for cls in OPTIONS.values()
    for d in declared_options(cls)
}

# what another format exports instead of an option only some formats have
_INSTEAD = {
    ("image_size", "lerobot"): "lerobot exports the training-size copies where every episode has them, else the "
    "recorded frames (`convert --image-size ROLE=WxH` makes the copies)",
    ("image_size", "foxglove"): "foxglove exports the recorded frames, or with --small-images the training-size "
    "copies (`convert --image-size ROLE=WxH` makes them)",
}


def _for_formats(name: str) -> str:
    """The help of an option that only some formats take starts with them (``gnm: ``)."""
    formats = TAKEN_BY.get(name, [])
    return "" if len(formats) == len(OPTIONS) else ", ".join(sorted(formats)) + ": "


@click.command("export")
@click.argument("dataset", type=click.Path(exists=True, file_okay=False))
@click.option(
    "--format",
    "fmt",
    type=click.Choice(sorted(FORMATS)),
    default="gnm",
    show_default=True,
    help="Export layout: " + "; ".join(f"{k}: {v.description}" for k, v in sorted(FORMATS.items())) + ".",
)
@stage_options(*OPTIONS.values(), help_prefix=_for_formats)
@executor_options
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
def command(dataset: str, fmt: str, quiet: bool, executor: Executor | None, **given: Any) -> None:
    """Export a dataset to another training layout.

    gnm: the visualnav-transformer layout (GNM, ViNT, NoMaD): one folder of
    0.jpg ... and traj_data.pkl per forward-moving segment, train/test
    traj_names.txt split by episode, and the data_config.yaml entry.

    lerobot: a LeRobot v3.0 dataset (meta/, data/, videos/) that LeRobotDataset reads.

    foxglove: one MCAP per episode with Foxglove's well-known schemas, and a layout.json for the Foxglove app.
    """
    run, options_class = get_exporter(fmt)
    ctx = click.get_current_context()
    for name, value in given.items():  # a flag of another format: refused, not silently dropped
        if fmt not in TAKEN_BY[name] and ctx.get_parameter_source(name) is ParameterSource.COMMANDLINE:
            instead = _INSTEAD.get((name, fmt), f"{fmt} has no such option")
            formats = ", ".join(f"--format {f}" for f in TAKEN_BY[name])
            raise UsageError(f"{flag_for(ctx.command, name).split('/')[-1]} {value}: applies to {formats} only; "
                             f"{instead}; drop it")  # fmt: skip
    check_output_dir(given["out"])  # under a file, /proc or /sys, not writable: one clear line before any work
    echo_report(run(dataset, build(options_class, given), executor=executor, progress=not quiet))


def echo_report(report: ExportReport) -> None:
    """What an export did, the same for every format: the episodes it left out, its warnings and its failed
    episodes (stderr), then its summary (:meth:`~huron_data.exports.target.ExportReport.lines`, stdout); then one
    error naming the first failure, if any (exit status non-zero)."""
    for eid, reason in report.left_out.items():
        click.echo(f"skipped  {eid}: {say(reason)}", err=True)
    for warning in report.warnings:
        click.echo(f"warning: {say(warning)}", err=True)
    for r in report.failed:
        click.echo(f"failed   {r.episode_id}: {say(r.reason)}", err=True)
    for line in report.lines():
        click.echo(line)
    report.raise_for_failures()
