"""``huron-data chain``: AR-tag trajectory chaining (anchors, matches, materialized pairs)."""

from __future__ import annotations

import time

import click

from cli.common import detections_option, executor_options, workers_option
from huron_data.runner import Executor

# options fields whose flag is not the field name (cli.main maps option errors to these)
OPTION_FLAGS = {"average": "--no-average"}


@click.command("chain")
@click.argument("dataset", type=click.Path(exists=True, file_okay=False))
@click.option(
    "--nm",
    type=click.IntRange(0, 1000),
    default=18,
    show_default=True,
    help="N_m: largest offset n_cr, n_gr in frames.",
)
@click.option(
    "--rate",
    type=click.FloatRange(min=0.0, min_open=True),
    default=3.0,
    show_default=True,
    help="Frames per second at which offsets are counted (frames are picked by time).",
)
@click.option(
    "--camera", default="spherical", show_default=True, help="Camera whose frame indices anchors and pairs refer to."
)
@click.option(
    "--materialize",
    "materialize",
    type=click.IntRange(0),
    default=1,
    show_default=True,
    help="Pairs written per match to derived/chain_pairs.parquet.",
)
@click.option("--laps", is_flag=True, help="Also match passes of one tag within one episode (laps).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the materialized pairs.")
@click.option(
    "--max-tilt",
    "max_tilt_deg",
    type=click.FloatRange(min=0.0),
    default=8.0,
    show_default=True,
    help="Drop matches whose relative pose tilts more than this, degrees.",
)
@click.option(
    "--max-range",
    "max_range_m",
    type=click.FloatRange(min=0.0, min_open=True),
    default=6.0,
    show_default=True,
    help="Ignore detections farther than this from the camera, m.",
)
@click.option(
    "--no-average", is_flag=True, help="Anchor on the best detection instead of the mean of the consistent ones."
)
@detections_option
@workers_option
@executor_options
@click.option("--no-progress", is_flag=True, help="Do not show a progress bar.")
def command(
    dataset: str,
    nm: int,
    rate: float,
    camera: str,
    materialize: int,
    laps: bool,
    seed: int,
    max_tilt_deg: float,
    max_range_m: float,
    no_average: bool,
    detections: str,
    workers: int,
    no_progress: bool,
    executor: Executor | None,
) -> None:
    """Chain trajectories of different episodes through AR tags (SACSoN appendix).

    Writes derived/chain_anchors.parquet, chain_matches.parquet and chain_pairs.parquet
    and records the options and a summary under derived.chains in the manifest.
    """
    from huron_data.processors.chain import ChainOptions, run_chain

    options = ChainOptions(
        detections=detections,
        nm=nm,
        rate=rate,
        camera=camera,
        laps=laps,
        max_tilt_deg=max_tilt_deg,
        max_range_m=max_range_m,
        average=not no_average,
        materialize=materialize,
        seed=seed,
        workers=workers,
    )
    start = time.perf_counter()
    report = run_chain(dataset, options, executor=executor, progress=not no_progress)
    for warning in report.warnings:
        click.echo(f"huron-data: {warning}", err=True)
    report.raise_for_failures()
    s = report.summary
    for eid in s["episodes_without_tags"]:
        click.echo(f"episode {eid}: no AR tag detections, skipped", err=True)
    for eid in s["episodes_without_camera"]:
        click.echo(f"episode {eid}: no camera {camera!r}, skipped", err=True)
    if s["tags_in_one_episode"]:
        click.echo(
            f"tags seen in one episode only (no match): {', '.join(map(str, s['tags_in_one_episode']))}", err=True
        )
    click.echo(
        f"chain: {s['episodes']} episodes, {s['anchors']} anchors, {s['matches']} matches "
        f"({s['dropped_matches']} dropped by the tilt/z check, {s['matches_with_pairs']} with pairs), "
        f"{s['pairs_available']} chained pairs available, {s['pairs']} materialized in {dataset}/derived; "
        f"{time.perf_counter() - start:.2f} s"
    )
