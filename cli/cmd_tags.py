"""``huron-data tags DATASET``: fiducial tags found in a camera's stored images (``tag_detections``)."""

from __future__ import annotations

import click

from cli.common import echo_stage_notes, executor_options, workers_option
from huron_data.runner import Executor

# options fields whose flag is not the field name (cli.main maps option errors to these)
OPTION_FLAGS = {"tag_sizes": "--tag-size", "episodes": "--episode", "max_reprojection_px": "--max-reprojection"}


@click.command("tags")
@click.argument("dataset", type=click.Path(exists=True, file_okay=False))
@click.option("--camera", default="fisheye", show_default=True, help="Camera role whose images are searched.")
@click.option(
    "--family",
    default="apriltag_36h11",
    show_default=True,
    help="Tag family: apriltag_16h5, apriltag_25h9, apriltag_36h10, apriltag_36h11, "
    "aruco_<4-7>x<4-7>_<50|100|250|1000> (e.g. aruco_5x5_1000, aruco_detect's default), aruco_original, "
    "aruco_mip_36h12.",
)
@click.option(
    "--tag-size",
    "tag_size",
    multiple=True,
    required=True,
    help="Edge of the tags' black square in metres (e.g. 0.2); ID=METRES for a tag of another size (repeatable).",
)
@click.option("--frame-step", type=click.IntRange(1), default=1, show_default=True, help="Search every n-th frame.")
@click.option(
    "--upsample",
    type=click.IntRange(1, 4),
    default=1,
    show_default=True,
    help="Also search each image enlarged this many times: finds tags of 2-3 pixels per cell, costs ~n^2 time.",
)
@click.option(
    "--max-reprojection",
    type=click.FloatRange(min=0.0, min_open=True),
    default=3.0,
    show_default=True,
    help="Drop a tag whose posed corners miss the found ones by more than this (RMS pixels).",
)
@click.option("--episode", "episodes", multiple=True, help="Only these episodes (repeatable).")
@workers_option
@executor_options
@click.option("--force", is_flag=True, help="Redo episodes already processed with the same options.")
@click.option("--no-progress", is_flag=True, help="No progress bar.")
def command(
    dataset: str,
    camera: str,
    family: str,
    tag_size: tuple[str, ...],
    frame_step: int,
    upsample: int,
    max_reprojection: float,
    episodes: tuple[str, ...],
    workers: int,
    force: bool,
    no_progress: bool,
    executor: Executor | None,
) -> None:
    """Find fiducial tags in the images of one camera and pose them (for `chain` and `graph`)."""
    from huron_data.processors.tags import TagsOptions, run_tags
    from huron_data.processors.tags.options import parse_tag_sizes

    default, per_id = parse_tag_sizes(tag_size)
    options = TagsOptions(
        camera=camera,
        family=family,
        tag_size=default,
        tag_sizes=per_id,
        frame_step=frame_step,
        upsample=upsample,
        max_reprojection_px=max_reprojection,
        episodes=tuple(episodes),
        force=force,
        workers=workers,
    )
    report = run_tags(dataset, options, executor=executor, progress=not no_progress)
    echo_stage_notes(report)
    s = report.summary
    tags = ", ".join(str(t) for t in s.get("tags", [])) or "none"
    click.echo(
        f"episodes {s.get('episodes', 0)}  frames {s.get('frames', 0)}  detections {s.get('detections', 0)}  "
        f"tags {tags}"
    )
