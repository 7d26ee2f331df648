"""huron-data export DATASET --format gnm -o OUT"""

from __future__ import annotations

from typing import Any

import click

from cli.common import executor_options, scene_window_options, workers_option
from huron_data.errors import UsageError
from huron_data.exports import FORMATS

# stage option fields whose flag is not their name
OPTION_FLAGS = {
    "out": "--output",
    "tolerance_s": "--tolerance",
    "start_s": "--start",
    "end_s": "--end",
    "trail_s": "--trail",
    "images": "--small-images",
    "hfov_deg": "--hfov",
}


# what each other format exports instead of a --image-size (which only gnm resizes to)
_STORED_SIZES = {
    "lerobot": "lerobot exports the training-size copies where every episode has them, else the recorded frames "
    "(`convert --image-size ROLE=WxH` makes the copies)",
    "foxglove": "foxglove exports the recorded frames, or with --small-images the training-size copies "
    "(`convert --image-size ROLE=WxH` makes them)",
}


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
    default=None,
    help="Sampling rate by time, Hz [default: the camera's frame rate, at most 4].",
)
@click.option(
    "--image-size",
    default=None,
    metavar="WxH",
    help="gnm: image size [default: 160x120 fisheye and --view front, 256x128 raw spherical, 128x128 front_lens].",
)
@click.option(
    "--view",
    type=click.Choice(["auto", "raw", "front", "front_lens"]),
    default="auto",
    show_default=True,
    help="gnm: what each image of a 360 camera is: front = an undistorted forward perspective view through the "
    "camera model, raw = the stored frame, front_lens = the forward lens's circle; auto = front for a "
    "dual-fisheye camera, raw otherwise.",
)
@click.option(
    "--hfov",
    "hfov_deg",
    type=click.FloatRange(10.0, 160.0),
    default=120.0,
    show_default=True,
    help="gnm: horizontal field of view of --view front, degrees.",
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
@executor_options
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
@click.option("--cameras", default=None, metavar="CAM[,CAM]", help="lerobot: cameras to export [default: all].")
@click.option(
    "--fps", type=click.IntRange(min=1), default=None, help="lerobot: frames per second [default: the data's]."
)
@click.option(
    "--codec", type=click.Choice(["h264", "av1"]), default="h264", show_default=True, help="lerobot: video codec."
)
@click.option(
    "--episodes", default=None, metavar="ID[,ID]", help="lerobot, foxglove: episodes to export [default: all]."
)
@scene_window_options("foxglove: ")
@click.option(
    "--compression",
    type=click.Choice(["none", "lz4", "zstd"]),
    default="none",
    show_default=True,
    help="foxglove: MCAP chunk compression.",
)
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
def command(
    dataset,
    fmt,
    output,
    camera,
    rate,
    image_size,
    split,
    seed,
    workers,
    min_length,
    stop_speed,
    tolerance,
    name,
    quiet,
    executor,
    view="auto",
    hfov_deg=120.0,
    cameras=None,
    fps=None,
    codec="h264",
    episodes=None,
    chain=None,
    start_s=None,
    end_s=None,
    small_images=False,
    trail_s=2.0,
    panorama=False,
    compression="none",
):
    """Export a dataset to another training layout.

    gnm: the visualnav-transformer layout (GNM, ViNT, NoMaD): one folder of
    0.jpg ... and traj_data.pkl per forward-moving segment, train/test
    traj_names.txt split by episode, and the data_config.yaml entry.

    lerobot: a LeRobot v3.0 dataset (meta/, data/, videos/) that LeRobotDataset reads.

    foxglove: one MCAP per episode with Foxglove's well-known schemas, and a layout.json for the Foxglove app.
    """
    from huron_data.format.paths import check_output_dir

    if image_size is not None and fmt != "gnm":
        instead = _STORED_SIZES.get(fmt, f"{fmt} keeps the stored image sizes")
        raise UsageError(f"--image-size {image_size}: applies to --format gnm only; {instead}; drop it")
    check_output_dir(output)  # under a file, /proc or /sys, not writable: one clear line before any work
    from huron_data.exports import get_exporter

    run, options_class = get_exporter(fmt)
    if fmt == "foxglove":
        options = options_class(
            out=output,
            episodes=tuple(episodes.split(",")) if episodes else (),
            chain=chain,
            start_s=start_s,
            end_s=end_s,
            images="small" if small_images else "full",
            trail_s=trail_s,
            panorama=panorama,
            compression=compression,
            workers=workers,
        )
        report = run(dataset, options, executor=executor, progress=not quiet)
        for w in report.warnings:
            click.echo(f"warning: {w}", err=True)
        for r in report.failed:
            click.echo(f"failed   {r.episode_id}: {r.reason}", err=True)
        click.echo(
            f"{report.out}: {len(report.files)} MCAP files ({len(report.done)} written, {len(report.skipped)} "
            f"unchanged), {report.bytes / 1e6:.1f} MB in {report.seconds:.1f} s; open them in Foxglove with "
            f"{report.out}/layout.json"
        )
        report.raise_for_failures()
        return
    if fmt == "lerobot":
        lerobot = {
            "out": output,
            "cameras": cameras,
            "fps": fps,
            "codec": codec,
            "episodes": episodes,
            "workers": workers,
        }
        report = run(
            dataset,
            options_class(**{k: v for k, v in lerobot.items() if v is not None}),
            executor=executor,
            progress=not quiet,
        )
        for eid, reason in ((r.episode_id, r.reason) for r in report.skipped):
            click.echo(f"skipped  {eid}: {reason}", err=True)
        for w in report.warnings:
            click.echo(f"warning: {w}", err=True)
        click.echo(
            f"{report.out}: LeRobot v3.0, {len(report.done)} episodes, {report.frames} frames at {report.fps} fps "
            f"({', '.join(report.cameras)}), {report.seconds:.1f} s"
        )
        return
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
        "view": view,
        "hfov_deg": hfov_deg,
    }
    options = options_class(**{k: v for k, v in fields.items() if v is not None})
    echo_report(run(dataset, options, executor=executor, progress=not quiet))


def echo_report(report: Any) -> None:
    """What an export did: skipped episodes and warnings (stderr), the summary line and where to look."""
    for eid, reason in report.skipped_episodes.items():
        click.echo(f"skipped  {eid}: {reason}", err=True)
    for w in report.warnings:
        click.echo(f"warning: {w}", err=True)
    w, h = report.image_size
    click.echo(
        f"{report.out}: {report.n_segments} segments, {report.frames} images ({report.camera} {report.view} {w}x{h}, "
        f"{report.rate_hz:g} Hz), train {len(report.train)} / test {len(report.test)} segments, "
        f"metric_waypoint_spacing {report.spacing_m:.4f} m, {report.seconds:.1f} s"
    )
    click.echo(f"see {report.out}/README.md for the training config keys")
