"""huron-data plot DATASET (--episode E | --chain ID) -o FILE.png"""

from __future__ import annotations

from pathlib import Path

import click

from huron_data.errors import UsageError


@click.command("plot")
@click.argument("dataset", type=click.Path())
@click.option("--episode", help="Draw one episode: robot path, pedestrian tracks, AR tags.")
@click.option("--chain", "chain_id", type=int, help="Draw one chained pair (an id of derived/chain_pairs).")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="PNG file to write.")
def command(dataset: str, episode: str | None, chain_id: int | None, output: str) -> None:
    """Draw an episode or a chained pair as a PNG."""
    from huron_data.format.paths import check_output_file
    from huron_data.format.reader import Dataset

    check_output_file(output, "plot output")
    check_picture_format(output)
    if episode is not None and chain_id is None:
        from huron_data.processors.pedestrians import plot_episode

        path = plot_episode(Dataset(dataset), episode, output)
    elif chain_id is not None and episode is None:
        from huron_data.processors.chain import plot_chain

        path = plot_chain(Dataset(dataset), chain_id, output)
    else:
        raise UsageError("give exactly one of --episode E or --chain ID")
    click.echo(f"wrote {path}")


def check_picture_format(output: str) -> None:
    """A :class:`UsageError` naming ``output`` unless its extension is a picture format matplotlib writes."""
    from matplotlib.backend_bases import FigureCanvasBase

    suffix = Path(output).suffix.lower()
    formats = sorted(FigureCanvasBase.get_supported_filetypes())
    if suffix[1:] not in formats:
        what = f"{suffix} is not a picture format" if suffix else "has no extension"
        others = " ".join(f".{f}" for f in formats if f not in ("png", "pdf", "svg"))
        raise UsageError(f"plot output {output}: {what}; name it .png, .pdf or .svg (or {others})")
