"""huron-data export DATASET --format gnm -o OUT"""

from __future__ import annotations

from typing import Any

import click

from cli.common import workers_option
from huron_data.exports import FORMATS

# stage option fields whose flag is not their name
OPTION_FLAGS = {"out": "--output", "tolerance_s": "--tolerance"}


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
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(file_okay=False),
    help="Export directory: new, empty, or an earlier export (replaced).",
)
@click.option("--camera", default="fisheye", show_default=True, help="Camera role to export (fisheye, spherical).")
@click.option(
    "--rate",
    type=click.FloatRange(min=0.0, min_open=True),
    default=4.0,
    show_default=True,
    help="Sampling rate by time, Hz.",
)
@click.option(
    "--image-size", default=None, metavar="WxH", help="Image size [default: 160x120 fisheye, 256x128 spherical]."
)
@click.option(
    "--split",
    type=click.FloatRange(0.0, 1.0),
    default=0.8,
    show_default=True,
    help="Share of episodes in the train split.",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the episode shuffle (numpy Generator).")
@workers_option
@click.option(
    "--min-length",
    type=click.IntRange(min=1),
    default=None,
    help="Drop segments shorter than this many samples [default: 15].",
)
@click.option(
    "--stop-speed",
    type=click.FloatRange(min=0.0),
    default=0.05,
    show_default=True,
    help="Cut where the speed over a sample interval is below this, m/s.",
)
@click.option(
    "--tolerance",
    type=click.FloatRange(min=0.0),
    default=None,
    help="Largest gap between a sample time and its frame, s [default: half a period].",
)
@click.option(
    "--name", default="sacson", show_default=True, help="Dataset key in the training configs and the split folder name."
)
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
def command(
    dataset, fmt, output, camera, rate, image_size, split, seed, workers, min_length, stop_speed, tolerance, name, quiet
):
    """Export a dataset to another training layout.

    gnm: the visualnav-transformer layout (GNM, ViNT, NoMaD): one folder of
    0.jpg ... and traj_data.pkl per forward-moving segment, train/test
    traj_names.txt split by episode, and the data_config.yaml entry.
    """
    from huron_data.exports import get_exporter

    run, options_class = get_exporter(fmt)
    fields: dict[str, Any] = {
        "out": output,
        "camera": camera,
        "rate": rate,
        "image_size": image_size,
        "split": split,
        "seed": seed,
        "workers": workers,
        "min_length": min_length,
        "stop_speed": stop_speed,
        "tolerance_s": tolerance,
        "name": name,
    }
    options = options_class(**{k: v for k, v in fields.items() if v is not None})
    echo_report(run(dataset, options, progress=not quiet))


def echo_report(report: Any) -> None:
    """What an export did: skipped episodes and warnings (stderr), the summary line and where to look."""
    for eid, reason in report.skipped_episodes.items():
        click.echo(f"skipped  {eid}: {reason}", err=True)
    for w in report.warnings:
        click.echo(f"warning: {w}", err=True)
    w, h = report.image_size
    click.echo(
        f"{report.out}: {report.n_segments} segments, {report.frames} images ({report.camera} {w}x{h}, "
        f"{report.rate_hz:g} Hz), train {len(report.train)} / test {len(report.test)} segments, "
        f"metric_waypoint_spacing {report.spacing_m:.4f} m, {report.seconds:.1f} s"
    )
    click.echo(f"see {report.out}/README.md for the training config keys")
