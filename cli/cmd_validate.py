"""huron-data validate DATASET"""

from __future__ import annotations

import sys

import click


@click.command("validate")
@click.argument("dataset", type=click.Path())
@click.option("--no-checksums", is_flag=True, help="Skip the checksum (xxh3-128) of every file.")
def command(dataset: str, no_checksums: bool) -> None:
    """Check schemas, row counts, image locations and checksums; exit 1 listing every problem."""
    from huron_data.format.validate import validate_dataset

    problems = validate_dataset(dataset, checksums=not no_checksums)
    if problems:
        for p in problems:
            click.echo(f"problem: {p}", err=True)
        click.echo(f"{dataset}: {len(problems)} problem(s)", err=True)
        sys.exit(1)
    click.echo(f"{dataset}: ok")
