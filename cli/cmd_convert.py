"""huron-data convert INPUT... -o DATASET"""

from __future__ import annotations

import re
import sys
from collections.abc import Iterable

import click

from cli.common import executor_options, parse_key_values, with_flags, workers_option
from huron_data.errors import HuronError, UsageError
from huron_data.runner import Executor
from huron_data.stage import OptionError

_SIZE = re.compile(r"^(\d+)x(\d+)$")

# ConvertOptions fields whose flag is not the click option of the same name
OPTION_FLAGS = {
    "topics": "--topic",
    "labels": "--label",
    "image_sizes": "--image-size",
    "camera_models": "--camera-model",
    "group_splits": "--no-group-splits",
    "source_sha256": "--no-sha256",
    "fsync": "--no-fsync",
}
_STATUS = {"done": "converted", "skipped": "skipped"}


def parse_image_sizes(items: Iterable[str] | None) -> dict[str, tuple[int, int]]:
    sizes = {}
    for item in items or ():
        for part in item.split(","):
            cam, _, size = part.partition("=")
            m = _SIZE.match(size.strip())
            if not cam or not m:
                raise UsageError(f"--image-size expects CAMERA=WxH[,CAMERA=WxH], e.g. spherical=256x128, got {part!r}")
            sizes[cam.strip()] = (int(m.group(1)), int(m.group(2)))
    return sizes


@click.command("convert")
@click.argument("inputs", nargs=-1, required=True)
@click.option(
    "-o", "--output", required=True, type=click.Path(file_okay=False), help="Dataset directory (created or resumed)."
)
@click.option("--profile", default="huron", show_default=True, help="Topic profile: built-in name or YAML file.")
@click.option(
    "--topic", "topics", multiple=True, metavar="ROLE=/name", help="Bind a role to a topic, overriding the profile."
)
@click.option(
    "--label",
    "labels",
    multiple=True,
    metavar="KEY=VALUE",
    help="Label every episode (e.g. environment=hall, subset=naive).",
)
@click.option(
    "--image-size",
    "image_sizes",
    multiple=True,
    metavar="CAM=WxH",
    help="Also store training-size copies, e.g. spherical=256x128,fisheye=160x120.",
)
@click.option(
    "--camera-model",
    "camera_models",
    multiple=True,
    metavar="CAM=MODEL",
    help="Override a camera's model, e.g. spherical=equirectangular for stitched panoramas "
    "(dual_fisheye, equirectangular; docs/CAMERAS.md).",
)
@workers_option
@executor_options
@click.option("--keep-going", is_flag=True, help="Record a bad recording as a failed episode and go on.")
@click.option("--recover", is_flag=True, help="Read ROS 1 bags with a broken index by scanning their chunks.")
@click.option("--no-group-splits", is_flag=True, help="Do not join <name>_<N>.bag files into one recording.")
@click.option(
    "--no-sha256",
    is_flag=True,
    help="Skip the sha256 provenance digest of the sources (resuming still checks their bytes, by xxh3-128).",
)
@click.option(
    "--no-fsync",
    is_flag=True,
    help="Skip fsync (scratch outputs): still atomic against crashes, not against power loss.",
)
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
def command(
    inputs: tuple[str, ...],
    output: str,
    profile: str,
    topics: tuple[str, ...],
    labels: tuple[str, ...],
    image_sizes: tuple[str, ...],
    camera_models: tuple[str, ...],
    workers: int,
    keep_going: bool,
    recover: bool,
    no_group_splits: bool,
    no_sha256: bool,
    no_fsync: bool,
    quiet: bool,
    executor: Executor | None,
) -> None:
    """Convert raw recordings (ROS 1 .bag, ROS 2 sqlite3/MCAP, MCAP) into a dataset, one episode per recording.

    Re-running skips episodes already converted from the same bytes; an
    interrupted run leaves no half episode.
    """
    from huron_data.convert import ConvertOptions, run_convert

    options = ConvertOptions(
        inputs=inputs,
        profile=profile,
        topics=parse_key_values(topics, "--topic"),
        labels=parse_key_values(labels, "--label"),
        image_sizes=parse_image_sizes(image_sizes),
        camera_models=parse_key_values(camera_models, "--camera-model"),
        recover=recover,
        keep_going=keep_going,
        group_splits=not no_group_splits,
        fsync=not no_fsync,
        source_sha256=not no_sha256,
        workers=workers,
    )
    try:
        report = run_convert(output, options, executor=executor, progress=not quiet)
    except OptionError:
        raise
    except HuronError as err:
        err.args = (with_flags(str(err), command, OPTION_FLAGS),)
        raise
    for w in report.warnings:
        click.echo(f"note: {with_flags(w, command, OPTION_FLAGS)}", err=True)
    for r in report.results:
        if r.status == "failed":
            click.echo(f"FAILED  {r.episode_id}: {with_flags(r.reason, command, OPTION_FLAGS)}", err=True)
            continue
        extra = ""
        if r.status == "done":
            extra = f" ({r.seconds:.1f} s, {r.value['bytes'] / 1e6 / max(r.seconds, 1e-9):.1f} MB/s)"
        click.echo(f"{_STATUS[r.status]:<9} {r.episode_id}{extra}")
        for w in r.value.get("warnings", []):
            click.echo(f"  warning: {w}", err=True)
    click.echo(f"{output}: {len(report.done)} converted, {len(report.skipped)} skipped, {len(report.failed)} failed")
    if not report.ok:
        sys.exit(1)
