"""huron-data demo -o OUT: the whole pipeline on a built-in synthetic sample."""

from __future__ import annotations

import time
from pathlib import Path

import click


def _step(title: str, args: list[str]) -> None:
    from cli.main import cli

    click.secho(f"\n== {title}: huron-data {' '.join(args)}", bold=True)
    t0 = time.perf_counter()
    try:
        cli.main(args=args, prog_name="huron-data", standalone_mode=False)
    except SystemExit as exc:  # sub-commands exit non-zero when something failed
        if exc.code not in (0, None):
            raise click.ClickException(f"demo step {title!r} failed (exit {exc.code})") from exc
    click.echo(f"   ({time.perf_counter() - t0:.1f} s)")


@click.command("demo")
@click.option("-o", "--output", default="demo_out", show_default=True, type=click.Path(file_okay=False))
@click.option("--episodes", default=3, show_default=True, type=click.IntRange(2, 50), help="Synthetic episodes (days).")
@click.option("--minutes", default=1.5, show_default=True, type=click.FloatRange(0.2, 60), help="Minutes per episode.")
@click.option("--workers", "-j", default=2, show_default=True, type=click.IntRange(1, 64))
@click.option("--seed", default=0, show_default=True, type=int)
def command(output, episodes, minutes, workers, seed):
    """Synthesize a HuRoN-like sample, convert it, extract pedestrians, chain trajectories,
    simulate the social-force data, export for GNM and draw pictures: no data to download."""
    out = Path(output)
    rec, ds, sim, gnm = out / "recordings", out / "dataset", out / "social_force", out / "gnm"
    w = str(workers)
    _step("synthesize recordings with ground truth", ["synth", "-o", str(rec), "--episodes", str(episodes), "--minutes", str(minutes), "--seed", str(seed), "--workers", w])
    _step("convert", ["convert", str(rec), "-o", str(ds), "--image-size", "spherical=256x128,fisheye=160x120", "--workers", w, "--label", "environment=synthetic"])
    _step("validate", ["validate", str(ds)])
    _step("pedestrian trajectories", ["pedestrians", str(ds), "--workers", w])
    _step("AR-tag trajectory chaining", ["chain", str(ds), "--materialize", "4"])
    _step("topological graph", ["graph", str(ds)])
    _step("social-force simulation", ["simulate", "-o", str(sim), "--scenarios", "2000", "--seed", str(seed)])
    # the sample records its cameras at 3 fps, so waypoints are spaced at 3 Hz (GNM's own data uses 4)
    _step("GNM export", ["export", str(ds), "--format", "gnm", "-o", str(gnm), "--rate", "3", "--workers", w])
    first = sorted(p.name for p in (ds / "episodes").iterdir())[0]
    _step("plot an episode", ["plot", str(ds), "--episode", first, "-o", str(out / f"{first}.png")])
    _step("plot a chained pair", ["plot", str(ds), "--chain", "0", "-o", str(out / "chain_0.png")])
    _step("dataset figures", ["info", str(ds)])
    click.secho(f"\ndemo outputs in {out}/: recordings/ (bags + ground truth), dataset/, social_force/, gnm/, *.png", bold=True)
