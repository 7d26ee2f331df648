"""huron-data convert INPUT... -o DATASET"""

from __future__ import annotations

import re
import sys

import click

from cli.common import parse_key_values, workers_option
from huron_data.errors import UsageError

_SIZE = re.compile(r"^(\d+)x(\d+)$")


def parse_image_sizes(items) -> dict[str, tuple[int, int]]:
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
@click.option("-o", "--output", required=True, type=click.Path(file_okay=False), help="Dataset directory (created or resumed).")
@click.option("--profile", default="huron", show_default=True, help="Topic profile: built-in name or YAML file.")
@click.option("--topic", "topics", multiple=True, metavar="ROLE=/name", help="Bind a role to a topic, overriding the profile.")
@click.option("--label", "labels", multiple=True, metavar="KEY=VALUE", help="Label every episode (e.g. environment=hall, subset=naive).")
@click.option("--image-size", "image_sizes", multiple=True, metavar="CAM=WxH", help="Also store training-size copies, e.g. spherical=256x128,fisheye=160x120.")
@workers_option
@click.option("--keep-going", is_flag=True, help="Record a bad recording as a failed episode and go on.")
@click.option("--recover", is_flag=True, help="Read ROS 1 bags with a broken index by scanning their chunks.")
@click.option("--no-group-splits", is_flag=True, help="Do not join <name>_<N>.bag files into one recording.")
@click.option("--no-sha256", is_flag=True, help="Skip the sha256 provenance digest of the sources (resuming still checks their bytes, by xxh3-128).")
@click.option("--no-fsync", is_flag=True, help="Skip fsync (scratch outputs): still atomic against crashes, not against power loss.")
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
def command(inputs, output, profile, topics, labels, image_sizes, workers, keep_going, recover, no_group_splits, no_sha256, no_fsync, quiet):
    """Convert raw recordings (ROS 1 .bag, ROS 2 sqlite3/MCAP, MCAP) into a dataset, one episode per recording.

    Re-running skips episodes already converted from the same bytes; an
    interrupted run leaves no half episode.
    """
    from huron_data.convert import ConvertOptions, convert
    from huron_data.errors import UsageError as _U
    from huron_data.readers import load_profile

    options = ConvertOptions(image_sizes=parse_image_sizes(image_sizes), recover=recover, fsync=not no_fsync, source_sha256=not no_sha256)
    prof = load_profile(profile)
    roles = set(getattr(prof, "roles", {}) or {})
    topic_map = parse_key_values(topics, "--topic")
    for role in topic_map:
        if roles and role not in roles:
            raise _U(f"--topic {role}=...: unknown role; roles of profile {profile!r}: {', '.join(sorted(roles))}")
    for cam in options.image_sizes:
        if cam not in ("spherical", "fisheye"):
            raise _U(f"--image-size {cam}=...: unknown camera; cameras are spherical, fisheye")
    report = convert(
        inputs, output, profile=profile, topics=topic_map, labels=parse_key_values(labels, "--label"),
        options=options, workers=workers, keep_going=keep_going, group_splits=not no_group_splits, progress=not quiet,
    )
    for o in report.outcomes:
        if o.status == "failed":
            click.echo(f"FAILED  {o.episode_id}: {o.reason}", err=True)
        else:
            extra = f" ({o.seconds:.1f} s, {o.bytes / 1e6 / max(o.seconds, 1e-9):.1f} MB/s)" if o.status == "converted" else ""
            click.echo(f"{o.status:<9} {o.episode_id}{extra}")
            for w in o.warnings:
                click.echo(f"  warning: {w}", err=True)
    n_conv = sum(o.status == "converted" for o in report.outcomes)
    n_skip = sum(o.status == "skipped" for o in report.outcomes)
    click.echo(f"{output}: {n_conv} converted, {n_skip} skipped, {len(report.failed)} failed")
    if not report.ok:
        sys.exit(1)
