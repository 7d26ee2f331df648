"""huron-data info DATASET"""

from __future__ import annotations

import json
from typing import Any

import click


def _fmt_counts(counts: dict[str, Any]) -> str:
    """``odometry=120 scan=60 ... spherical=18``: the stream tables with rows, then the frames of every camera."""
    parts = [f"{table}={n}" for table, n in counts["tables"].items() if n]
    parts += [f"{camera}={n}" for camera, n in counts["frames"].items()]
    return " ".join(parts)


@click.command("info")
@click.argument("dataset", type=click.Path())
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
def command(dataset: str, as_json: bool) -> None:
    """Dataset figures (the paper's Table I: hours, km, episodes, interactions) and a per-episode table."""
    from huron_data.format.reader import Dataset
    from huron_data.format.summary import dataset_summary

    s = dataset_summary(Dataset(dataset))
    if as_json:
        click.echo(json.dumps(s, indent=2))
        return
    click.echo(f"dataset   {s['dataset']}  (format v{s['format_version']}, huron-data {s['tool_version']})")
    inter = s["interactions"] if s["interactions"] is not None else "n/a (run `huron-data pedestrians`)"
    click.echo(f"episodes  {s['episodes']}   hours {s['hours']:.3f}   km {s['km']:.3f}   interactions {inter}")
    if s["frames"]:
        click.echo("frames    " + "  ".join(f"{k} {v}" for k, v in s["frames"].items()))
    if s.get("interaction_metrics"):
        m = s["interaction_metrics"]
        click.echo(
            "Table IV  "
            + "  ".join(f"{k} {v:.3f}" if isinstance(v, (int, float)) else f"{k} n/a" for k, v in m.items())
        )
    tracks_from = (s["derived"].get("pedestrians") or {}).get("tracks_from") or {}
    if tracks_from:  # which detector produced the pedestrian tracks, and for how many episodes
        click.echo("tracks    " + "; ".join(f"{what} ({n} episode{'s' * (n != 1)})" for what, n in tracks_from.items()))
    for name, summ in s["derived"].items():
        if name != "pedestrians" and isinstance(summ, dict):
            scalars = {k: v for k, v in summ.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}
            if scalars:
                click.echo(
                    f"{name:<9} "
                    + "  ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in scalars.items())
                )
    if s["failed"]:
        click.echo(f"failed    {len(s['failed'])}")
        for eid, reason in s["failed"].items():
            click.echo(f"  {eid}: {reason}")
    if s["per_episode"]:
        click.echo("")
        click.echo(f"{'episode':<28} {'min':>7} {'m':>8}  counts")
        for r in s["per_episode"]:
            click.echo(
                f"{r['episode_id']:<28} {r['duration_s'] / 60:7.2f} {r['distance_m']:8.1f}  {_fmt_counts(r['counts'])}"
            )
