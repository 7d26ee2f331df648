"""``huron-data graph``: the topological graph of episodes (nodes at 0.5 fps, edges, AR association list)."""

from __future__ import annotations

import click


@click.command("graph")
@click.argument("dataset", type=click.Path(exists=True, file_okay=False))
@click.option("--episode", "episodes", multiple=True, help="Episode id (repeatable); default: every episode.")
@click.option("--fps", type=click.FloatRange(min=0.0, min_open=True), default=0.5, show_default=True, help="Node rate, frames per second.")
@click.option("--camera", default="spherical", show_default=True, help="Camera of the node images.")
@click.option("--export-images", "export_dir", type=click.Path(file_okay=False), default=None,
              help="Also write DIR/<episode>/<node>.jpg and DIR/<episode>/graph.json for deployment tools.")
@click.option("--no-progress", is_flag=True, help="Do not show a progress bar.")
def command(dataset, episodes, fps, camera, export_dir, no_progress):
    """Build the topological graph of each episode and store graph_nodes, graph_edges and graph_tags."""
    from tqdm import tqdm

    from huron_data.errors import UsageError
    from huron_data.format.reader import Dataset
    from huron_data.processors.graph import episode_graph, export_graph, write_graph

    ds = Dataset(dataset)
    chosen = list(episodes) or ds.episode_ids
    for eid in chosen:
        if eid not in ds.episode_ids:
            raise UsageError(f"dataset {dataset} has no complete episode {eid!r}; episodes: {', '.join(ds.episode_ids[:10]) or 'none'}")
    done, skipped = {}, {}
    for eid in tqdm(chosen, desc="graph", unit="episode", disable=no_progress):
        if camera not in ds.episode_meta(eid).get("cameras", {}):
            skipped[eid] = f"no camera {camera!r}"
            continue
        g = episode_graph(ds, eid, fps=fps, camera=camera)
        write_graph(ds, g)
        if export_dir:
            export_graph(ds, g, export_dir)
        done[eid] = {"nodes": g.nodes.num_rows, "edges": g.edges.num_rows, "tags": g.tags.num_rows}
    with ds.manifest_transaction() as m:
        entry = m.setdefault("derived", {}).setdefault("graph", {"episodes": {}})
        entry["options"] = {"fps": fps, "camera": camera}
        entry.setdefault("episodes", {}).update(done)
        entry["skipped"] = skipped
    for eid, why in skipped.items():
        click.echo(f"episode {eid}: {why}, skipped", err=True)
    for eid, c in done.items():
        click.echo(f"{eid}: {c['nodes']} nodes, {c['edges']} edges, {c['tags']} tag associations")
    if export_dir:
        click.echo(f"node images and graph.json under {export_dir}")
