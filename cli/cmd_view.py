"""huron-data view DATASET --episode E [--chain ID] [--start S --end S] [--panorama] (-o FILE.rrd | --web | --spawn)"""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Any

import click

from cli.common import scene_window_options

# option fields whose flag is not named like the field (cli/main.py maps errors to flags with this)
OPTION_FLAGS = {
    "episodes": "--episode",
    "start_s": "--start",
    "end_s": "--end",
    "out": "-o/--output",
    "images": "--small-images",
    "trail_s": "--trail",
    "web_port": "--web-port",
    "sink": "--web/--spawn",
}


def _interrupt(signum: int, frame: Any) -> None:
    # the first Ctrl-C (or SIGTERM) stops the viewer; more of them while it stops are ignored, so that they
    # cannot interrupt the stop itself
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    raise KeyboardInterrupt


def _print_report(report: Any, sink: str) -> None:
    for w in report.warnings:
        click.echo(f"warning: {w}", err=True)
    for r in report.failed:
        click.echo(f"failed   {r.episode_id}: {r.reason}", err=True)
    if sink == "save":
        for path in report.files:
            click.echo(f"wrote {path} (open it with `rerun {path}`)")
    click.echo(
        f"{report.summary['episodes']} episode(s), {report.frames} camera frames logged in "
        f"{report.seconds:.1f} s ({report.summary['frames_per_s']:.0f} frames/s)"
    )
    if sink == "spawn":
        click.echo(f"sent to the Rerun viewer at {report.url}")


@click.command("view")
@click.argument("dataset", type=click.Path(exists=True, file_okay=False))
@click.option(
    "--episode",
    "episodes",
    multiple=True,
    metavar="E",
    help="Episode to view; repeat for several (one recording each). Default: the chain's current episode.",
)
@scene_window_options()
@click.option(
    "-o",
    "--output",
    "out",
    type=click.Path(),
    default=None,
    help="Save a recording: FILE.rrd (one episode) or a directory of <episode>.rrd (several).",
)
@click.option("--web", is_flag=True, help="Serve the web viewer on 127.0.0.1 (see --port, --web-port).")
@click.option("--spawn", is_flag=True, help="Open the desktop viewer (the default when a display exists).")
@click.option(
    "--port",
    type=click.IntRange(1, 65535),
    default=9876,
    show_default=True,
    help="Port of the viewer's data (gRPC) server.",
)
@click.option(
    "--web-port",
    type=click.IntRange(1, 65535),
    default=9090,
    show_default=True,
    help="Port of the web viewer page (--web).",
)
@click.option(
    "--workers",
    "-j",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    help="Episodes logged at once (saving several).",
)
@click.option("--quiet", "-q", is_flag=True, help="No progress bar.")
def command(
    dataset,
    episodes,
    chain,
    start_s,
    end_s,
    out,
    web,
    spawn,
    port,
    web_port,
    small_images,
    trail_s,
    panorama,
    workers,
    quiet,
):
    """Look at episodes in the Rerun viewer: cameras with pedestrian boxes, the robot, LiDAR, tracks, AR tags,
    velocities. Cameras are shown as recorded (the spherical camera: its raw dual-fisheye image); --panorama adds
    an equirectangular panorama of each dual-fisheye camera.

    Needs the viewer extra: pip install 'huron-data[view]'. Rerun's viewer collects anonymous usage data unless
    told not to: run `rerun analytics disable` once.
    """
    from huron_data.viewers.rerun import ViewOptions, default_sink, import_rerun, run_view

    import_rerun()
    sink = default_sink(Path(out) if out is not None else None, web, spawn)
    options = ViewOptions(
        episodes=tuple(episodes),
        chain=chain,
        start_s=start_s,
        end_s=end_s,
        images="small" if small_images else "full",
        trail_s=trail_s,
        panorama=panorama,
        sink=sink,
        out=out,
        port=port,
        web_port=web_port,
        workers=workers,
    )
    if sink != "web":
        report = run_view(dataset, options, progress=not quiet)
        _print_report(report, sink)
    else:
        # Ctrl-C (or SIGTERM) ends `view --web` cleanly whenever it comes: while the episodes are logged, while
        # the lines are printed, while serving; the viewer is stopped with the signals ignored, and the exit is 0
        for sig in (signal.SIGINT, signal.SIGTERM):  # also when started with SIGINT ignored (a background job)
            signal.signal(sig, _interrupt)
        report = None
        try:
            report = run_view(dataset, options, progress=not quiet)
            _print_report(report, sink)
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
            if report is not None and report.server is not None:
                report.server.stop()
    report.raise_for_failures()
