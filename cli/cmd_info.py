"""huron-data info DATASET"""

from __future__ import annotations

import json
from typing import Any

import click

from cli.storage import with_storage_options


def _fmt_counts(counts: dict[str, Any]) -> str:
    """``odometry=120 scan=60 ... spherical=18``: the stream tables with rows, then the frames of every camera."""
    parts = [f"{table}={n}" for table, n in counts["tables"].items() if n]
    parts += [f"{camera}={n}" for camera, n in counts["frames"].items()]
    return " ".join(parts)


def describe_camera(c: dict[str, Any]) -> str:
    """One camera of ``info``: ``dual_fisheye 1280x640 (copies 256x128), frame theta_link; lens front: equidistant,
    190 deg, centre (0.25, 0.5), radius (0.25, 0.5), yaw 0 deg; ...; occlusion: robot body (back)``."""
    size = f"{c['width']}x{c['height']}"
    if c.get("small_size"):
        size += f" (copies {c['small_size'][0]}x{c['small_size'][1]})"
    parts = [f"{c['model']} {size}, frame {c['frame_id'] or '?'}"]
    for lens in c.get("lenses") or []:
        look = ", ".join(
            f"{k[:-4]} {float(lens[k]):g} deg" for k in ("yaw_deg", "pitch_deg", "roll_deg") if float(lens.get(k) or 0)
        )
        fov = float(lens.get("fov_deg", 190.0))
        parts.append(
            f"lens {lens.get('name', '?')}: {lens.get('projection', 'equidistant')}, {fov:g} deg, "
            f"centre ({float(lens['cx']):g}, {float(lens['cy']):g}), radius ({float(lens['rx']):g}, "
            f"{float(lens['ry']):g})" + (f", {look}" if look else "")
        )
    occ = c.get("occlusions") or []
    if occ:
        parts.append("occlusion: " + ", ".join(f"{o['what']} ({o['lens']})" for o in occ))
    if c.get("fx") is not None:
        intr = f"f {c['fx']:g}x{c.get('fy', c['fx']):g} px, centre ({c.get('cx', 0):g}, {c.get('cy', 0):g}) px"
        if c.get("fov_deg") is not None:
            intr = f"fov {c['fov_deg']:g} deg, " + intr
        parts.append(intr)
    if c.get("distortion"):
        d = c["distortion"]
        parts.append(f"distortion {d['model']} " + " ".join(f"{x:.4g}" for x in d["D"]))
    if c.get("mount_height_m") is not None:
        parts.append(f"mount height {c['mount_height_m']:g} m")
    return "; ".join(parts)


@click.command("info")
@click.argument("dataset", type=click.Path())
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
@with_storage_options
def command(dataset: str, as_json: bool, storage_options: dict[str, str] | None) -> None:
    """Dataset figures (the paper's Table I: hours, km, episodes, interactions), each camera's model (size, frame,
    lenses with their projection and field of view, occlusions, intrinsics) and a per-episode table.

    DATASET is a directory or a URL (s3://bucket/prefix, gs://...): there, the manifest and each episode.json are
    read (one GET each), no table or image."""
    from huron_data.format.reader import Dataset
    from huron_data.format.summary import dataset_summary, pedestrians_summary

    ds = Dataset(dataset, storage_options=storage_options)
    s = dataset_summary(ds)
    if as_json:
        click.echo(json.dumps(s, indent=2))
        return
    click.echo(f"dataset   {s['dataset']}  (format v{s['format_version']}, huron-data {s['tool_version']})")
    inter = s["interactions"] if s["interactions"] is not None else "n/a (run `huron-data pedestrians`)"
    click.echo(f"episodes  {s['episodes']}   hours {s['hours']:.3f}   km {s['km']:.3f}   interactions {inter}")
    if s["frames"]:
        click.echo("frames    " + "  ".join(f"{k} {v}" for k, v in s["frames"].items()))
    head = "cameras   "
    for name, variants in s["cameras"].items():
        for v in variants:
            n = len(v["episodes"])
            where = f" [{n} of {s['episodes']} episodes]" if len(variants) > 1 else ""
            click.echo(f"{head}{name}: {describe_camera(v['camera'])}{where}")
            head = " " * 10
    if s.get("interaction_metrics"):
        m = s["interaction_metrics"]
        click.echo(
            "Table IV  "
            + "  ".join(f"{k} {v:.3f}" if isinstance(v, (int, float)) else f"{k} n/a" for k, v in m.items())
        )
    peds = pedestrians_summary(ds)
    tracks_from = peds.tracks_from if peds is not None else {}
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
