"""huron-data view DATASET --episode E [--chain ID] [--start S --end S] [--panorama] (-o FILE.rrd | --web | --spawn)"""

from __future__ import annotations

import signal
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from cli.options import build, stage_options
from huron_data.viewers.options import ViewOptions
from huron_data.viewers.window import SceneWindow

if TYPE_CHECKING:
    from huron_data.viewers.rerun import ViewReport


def _interrupt(signum: int, frame: Any) -> None:
    # the first Ctrl-C (or SIGTERM) stops the viewer; more of them while it stops are ignored, so that they
    # cannot interrupt the stop itself
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    raise KeyboardInterrupt


def _print_report(report: ViewReport) -> None:
    for w in report.warnings:
        click.echo(f"warning: {w}", err=True)
    for r in report.failed:
        click.echo(f"failed   {r.episode_id}: {r.reason}", err=True)
    for line in report.lines():
        click.echo(line)


@click.command("view")
@click.argument("dataset", type=click.Path(exists=True, file_okay=False))
@stage_options(ViewOptions, only=("episodes",))
@stage_options(SceneWindow)
@stage_options(ViewOptions, only=("out",))
@click.option("--web", is_flag=True, help="Serve the web viewer on 127.0.0.1 (see --port, --web-port).")
@click.option("--spawn", is_flag=True, help="Open the desktop viewer (the default when a display exists).")
@stage_options(ViewOptions, only=("port", "web_port", "workers"))
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
def command(dataset: str, web: bool, spawn: bool, quiet: bool, **given: Any) -> None:
    """Look at episodes in the Rerun viewer: cameras with pedestrian boxes, the robot, LiDAR, tracks, AR tags,
    velocities. Cameras are shown as recorded (the spherical camera: its raw dual-fisheye image); --panorama adds
    an equirectangular panorama of each dual-fisheye camera.

    Needs the viewer extra: pip install 'huron-data[view]'. Rerun's viewer collects anonymous usage data unless
    told not to: run `rerun analytics disable` once.
    """
    from huron_data.viewers.rerun import default_sink, import_rerun, run_view

    import_rerun()
    out = given.get("out")
    sink = default_sink(Path(out) if out is not None else None, web, spawn)
    options = build(ViewOptions, given, sink=sink)
    if sink != "web":
        report = run_view(dataset, options, progress=not quiet)
        _print_report(report)
    else:
        # Ctrl-C (or SIGTERM) ends `view --web` cleanly whenever it comes: while the episodes are logged, while
        # the lines are printed, while serving; the viewer is stopped with the signals ignored, and the exit is 0
        for sig in (signal.SIGINT, signal.SIGTERM):  # also when started with SIGINT ignored (a background job)
            signal.signal(sig, _interrupt)
        served: ViewReport | None = None
        try:
            report = served = run_view(dataset, options, progress=not quiet)
            _print_report(report)
            if report.server is not None:
                click.echo(f"web viewer: {report.server.web_url}")
                click.echo("serving on 127.0.0.1 only; press Ctrl-C to stop")
                report.server.wait()
        except KeyboardInterrupt:
            click.echo("stopped the web viewer", err=True)
            return
        finally:
            for sig in (signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, signal.SIG_IGN)
            if served is not None and served.server is not None:
                served.server.stop()
    report.raise_for_failures()
