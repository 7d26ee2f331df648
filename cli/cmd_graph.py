"""``huron-data graph``: the topological graph of episodes (nodes at 0.5 fps, edges, AR association list)."""

from __future__ import annotations

import click

from cli.common import detections_option, executor_options, workers_option
from huron_data.runner import Executor

# options fields whose flag is not the field name (cli.main maps option errors to these)
OPTION_FLAGS = {"export_dir": "--export-images", "episodes": "--episode"}


@click.command("graph")
@click.argument("dataset", type=click.Path(exists=True, file_okay=False))
@click.option("--episode", "episodes", multiple=True, help="Episode id (repeatable); default: every episode.")
@click.option(
    "--fps",
    type=click.FloatRange(min=0.0, min_open=True),
    default=0.5,
    show_default=True,
    help="Node rate, frames per second.",
)
@click.option("--camera", default="spherical", show_default=True, help="Camera of the node images.")
@click.option(
    "--export-images",
    "export_dir",
    type=click.Path(file_okay=False),
    default=None,
    help="Also write DIR/<episode>/<node>.jpg and DIR/<episode>/graph.json for deployment tools.",
)
@detections_option
@workers_option
@executor_options
@click.option("--force", is_flag=True, help="Rebuild episodes already built with the same options.")
@click.option("--no-progress", is_flag=True, help="Do not show a progress bar.")
def command(
    dataset: str,
    episodes: tuple[str, ...],
    fps: float,
    camera: str,
    export_dir: str | None,
    detections: str,
    workers: int,
    force: bool,
    no_progress: bool,
    executor: Executor | None,
) -> None:
    """Build the topological graph of each episode and store graph_nodes, graph_edges and graph_tags."""
    from huron_data.processors.graph import GraphOptions, run_graph

    options = GraphOptions(
        detections=detections,
        fps=fps,
        camera=camera,
        episodes=tuple(episodes),
        export_dir=export_dir,
        force=force,
        workers=workers,
    )
    report = run_graph(dataset, options, executor=executor, progress=not no_progress)
    for warning in report.warnings:
        click.echo(f"huron-data: {warning}", err=True)
    report.raise_for_failures()
    for r in report.skipped:
        if not r.value:
            click.echo(f"episode {r.episode_id}: {r.reason}, skipped", err=True)
    for r in report.results:
        if r.value:
            c = r.value
            click.echo(f"{r.episode_id}: {c['nodes']} nodes, {c['edges']} edges, {c['tags']} tag associations")
    if export_dir:
        click.echo(f"node images and graph.json under {export_dir}")
