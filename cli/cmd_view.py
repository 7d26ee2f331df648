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
    raise KeyboardInterrupt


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
    report = run_view(dataset, options, progress=not quiet)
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
    server = report.server
    if sink == "web" and server is not None:
        for sig in (signal.SIGINT, signal.SIGTERM):  # also when started with SIGINT ignored (a background job)
            signal.signal(sig, _interrupt)
        try:  # a Ctrl-C that comes while the lines below are printed stops the viewer the same way
            click.echo(f"web viewer: {server.web_url}")
            click.echo("serving on 127.0.0.1 only; press Ctrl-C to stop")
            server.wait()
        except KeyboardInterrupt:
            click.echo("stopped the web viewer", err=True)
        finally:
            server.stop()
    elif sink == "spawn":
        click.echo(f"sent to the Rerun viewer at {report.url}")
    report.raise_for_failures()
