"""huron-data demo -o OUT: the whole pipeline on a built-in synthetic sample."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from huron_data.errors import ProcessingError
from huron_data.stage import StageReport


def _step(title: str, args: list[str], run: Callable[[], Any], show: Callable[[Any], None] | None = None) -> None:
    """Run one step of the tour under a header naming the equivalent command; ``show`` prints what ``run`` gave."""
    click.secho(f"\n== {title}: huron-data {' '.join(args)}", bold=True)
    t0 = time.perf_counter()
    result = run()
    if show is not None:
        show(result)
    click.echo(f"   ({time.perf_counter() - t0:.1f} s)")


def _echo_summary(report: StageReport) -> None:
    """Warnings, then one line: episodes done / skipped and the scalar entries of the stage's summary."""
    for warning in report.warnings:
        click.echo(f"huron-data: {warning}", err=True)
    report.raise_for_failures()
    scalars = [
        f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}"
        for k, v in report.summary_json().items()
        if isinstance(v, (int, float, str)) and not isinstance(v, bool)
    ]
    click.echo(
        f"{report.stage}: {len(report.done)} done, {len(report.skipped)} skipped"
        + (f"; {', '.join(scalars)}" if scalars else "")
    )


def _echo_lines(report: StageReport) -> None:
    """The report's own lines (``report.lines()``); a failed episode fails the step."""
    for line in report.lines():
        click.echo(line)
    report.raise_for_failures()


@click.command("demo")
@click.option("-o", "--output", default="demo_out", show_default=True, type=click.Path(file_okay=False))
# 6 one-minute episodes: 4 to train the predictor on, 2 held out for its Table III (val and test splits)
@click.option("--episodes", default=6, show_default=True, type=click.IntRange(2, 50), help="Synthetic episodes (days).")
@click.option("--minutes", default=1.0, show_default=True, type=click.FloatRange(0.2, 60), help="Minutes per episode.")
@click.option("--workers", "-j", default=2, show_default=True, type=click.IntRange(1, 64))
@click.option("--seed", default=0, show_default=True, type=int)
def command(output: str, episodes: int, minutes: float, workers: int, seed: int) -> None:
    """Synthesize a HuRoN-like sample, convert it, extract pedestrians, chain trajectories,
    simulate the social-force data, export for GNM and draw pictures: no data to download."""
    from cli import cmd_export, cmd_info
    from huron_data.convert import ConvertOptions, run_convert
    from huron_data.exports.gnm import GnmExportOptions, run_export_gnm
    from huron_data.format.reader import Dataset
    from huron_data.format.validate import validate_dataset
    from huron_data.processors.chain import ChainOptions, plot_chain, run_chain
    from huron_data.processors.graph import GraphOptions, run_graph
    from huron_data.processors.pedestrians import PedestriansOptions, plot_episode, run_pedestrians
    from huron_data.sim.simulate import SimulateOptions, run_simulate
    from huron_data.sim.synth import SynthOptions, run_synth

    out = Path(output)
    rec, ds, sim, gnm = out / "recordings", out / "dataset", out / "social_force", out / "gnm"
    w = str(workers)
    sizes = {"spherical": (256, 128), "fisheye": (160, 120)}

    synth = SynthOptions(episodes=episodes, minutes=minutes, seed=seed, workers=workers)
    _step(
        "synthesize recordings with ground truth",
        [
            "synth",
            "-o",
            str(rec),
            "--episodes",
            str(episodes),
            "--minutes",
            str(minutes),
            "--seed",
            str(seed),
            "--workers",
            w,
        ],
        lambda: run_synth(rec, synth),
        _echo_lines,
    )

    convert = ConvertOptions(
        inputs=(str(rec),), image_sizes=sizes, labels={"environment": "synthetic"}, workers=workers
    )

    def show_convert(report: StageReport) -> None:
        click.echo(f"{ds}: {len(report.done)} converted, {len(report.skipped)} skipped, {len(report.failed)} failed")
        report.raise_for_failures()

    _step(
        "convert",
        [
            "convert",
            str(rec),
            "-o",
            str(ds),
            "--image-size",
            "spherical=256x128,fisheye=160x120",
            "--workers",
            w,
            "--label",
            "environment=synthetic",
        ],
        lambda: run_convert(ds, convert),
        show_convert,
    )

    def validate() -> None:
        problems = validate_dataset(ds)
        for p in problems:
            click.echo(f"problem: {p}", err=True)
        if problems:
            raise ProcessingError(f"{ds}: {len(problems)} problem(s); the demo's dataset does not validate")
        click.echo(f"{ds}: ok")

    _step("validate", ["validate", str(ds)], validate)
    _step(
        "pedestrian trajectories",
        ["pedestrians", str(ds), "--workers", w],
        lambda: run_pedestrians(ds, PedestriansOptions(workers=workers)),
        _echo_summary,
    )
    _step(
        "AR-tag trajectory chaining",
        ["chain", str(ds), "--materialize", "4"],
        lambda: run_chain(ds, ChainOptions(materialize=4)),
        _echo_summary,
    )
    _step("topological graph", ["graph", str(ds)], lambda: run_graph(ds, GraphOptions()), _echo_summary)
    _step(
        "social-force simulation",
        ["simulate", "-o", str(sim), "--scenarios", "2000", "--seed", str(seed)],
        lambda: run_simulate(sim, SimulateOptions(n_scenarios=2000, seed=seed)),
        _echo_lines,
    )
    # the sample records its cameras at 3 fps, so waypoints are spaced at 3 Hz (GNM's own data uses 4)
    _step(
        "GNM export",
        ["export", str(ds), "--format", "gnm", "-o", str(gnm), "--rate", "3", "--workers", w],
        lambda: run_export_gnm(ds, GnmExportOptions(out=gnm, rate=3.0, workers=workers)),
        cmd_export.echo_report,
    )

    first = sorted(p.name for p in (ds / "episodes").iterdir())[0]
    episode_png, chain_png = out / f"{first}.png", out / "chain_0.png"
    _step(
        "plot an episode",
        ["plot", str(ds), "--episode", first, "-o", str(episode_png)],
        lambda: click.echo(f"wrote {plot_episode(Dataset(ds), first, episode_png)}"),
    )
    _step(
        "plot a chained pair",
        ["plot", str(ds), "--chain", "0", "-o", str(chain_png)],
        lambda: click.echo(f"wrote {plot_chain(Dataset(ds), 0, chain_png)}"),
    )
    ctx = click.get_current_context()
    _step("dataset figures", ["info", str(ds)], lambda: ctx.invoke(cmd_info.command, dataset=str(ds)))
    click.secho(
        f"\ndemo outputs in {out}/: recordings/ (bags + ground truth), dataset/, social_force/, gnm/, *.png", bold=True
    )
