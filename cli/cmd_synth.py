"""``huron-data synth``: write synthetic HuRoN-like bags with exact ground truth."""

from __future__ import annotations

from typing import TYPE_CHECKING

import click

from cli.common import executor_options, workers_option
from huron_data.sim.synth_bag import FORMATS

# what the spherical camera can render: huron_data.sim.synth.SPHERICAL_MODELS (a test keeps them equal), named here
# so that --help loads no renderer (cv2, pyarrow)
SPHERICAL_MODELS = ("dual_fisheye", "equirectangular")

if TYPE_CHECKING:
    from huron_data.sim.synth import SynthReport

# stage option fields whose flag is not their name
OPTION_FLAGS = {"fmt": "--format"}


@click.command("synth")
@click.option(
    "-o",
    "--out",
    "out_dir",
    required=True,
    type=click.Path(file_okay=False),
    help="Output directory (created); episodes already there are never overwritten.",
)
@click.option(
    "--episodes",
    type=click.IntRange(1, 10_000),
    default=2,
    show_default=True,
    help="Number of episodes (days) over the same route.",
)
@click.option(
    "--minutes",
    type=click.FloatRange(0.05, 600.0),
    default=1.0,
    show_default=True,
    help="Recorded minutes per episode.",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Seed; episode i uses SeedSequence([seed, i]).")
@click.option(
    "--format",
    "fmt",
    type=click.Choice(list(FORMATS)),
    default="ros1",
    show_default=True,
    help="ros1: OUT/episode_XXX.bag; ros2-mcap: OUT/episode_XXX/ (rosbag2, mcap storage).",
)
@click.option(
    "--spherical-model",
    "spherical_model",
    type=click.Choice(list(SPHERICAL_MODELS)),
    default="dual_fisheye",
    show_default=True,
    help="What the spherical camera records: dual_fisheye = the RICOH THETA S raw image (1280x640, two lens "
    "circles, the robot's body in the back lens; the huron profile's model); equirectangular = a stitched "
    "960x480 panorama (convert it with --camera-model spherical=equirectangular).",
)
@click.option(
    "--tag-family",
    "tag_family",
    metavar="NAME",
    default="apriltag_36h11",
    show_default=True,
    help="Family of the 12 fiducial tags on the walls (ids 0..11), as the cameras see them: e.g. apriltag_36h11, "
    "apriltag_25h9, aruco_4x4_50, aruco_5x5_1000, aruco_original (any cv2.aruco dictionary; see docs/SYNTH.md).",
)
@workers_option
@executor_options
@click.option("--no-progress", is_flag=True, help="Hide the progress bar.")
def command(out_dir, episodes, minutes, seed, fmt, spherical_model, tag_family, workers, no_progress, executor):
    """Synthesize EPISODES recordings of a HuRoN-like world (cameras, LiDAR, odometry, bumper, AR tags).

    Ground truth (robot and pedestrian poses, tag poses and family, T_world_odom) lies beside each
    bag in OUT/episode_XXX.truth/; see docs/SYNTH.md.
    """
    from huron_data.sim.synth import SynthOptions, run_synth

    options = SynthOptions(
        episodes=episodes,
        minutes=minutes,
        seed=seed,
        fmt=fmt,
        spherical_model=spherical_model,
        tag_family=tag_family,
        workers=workers,
    )
    echo_report(run_synth(out_dir, options, executor=executor, progress=not no_progress))


def echo_report(report: SynthReport) -> None:
    """The recordings written, one a line; a failed episode fails the command."""
    for p in report.paths:
        click.echo(str(p))
    report.raise_for_failures()
