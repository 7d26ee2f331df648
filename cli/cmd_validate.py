"""huron-data validate DATASET"""

from __future__ import annotations

import sys

import click

from cli.storage import with_storage_options


@click.command("validate")
@click.argument("dataset", type=click.Path())
@click.option("--no-checksums", is_flag=True, help="Skip the checksum (xxh3-128) of every file.")
@with_storage_options
def command(dataset: str, no_checksums: bool, storage_options: dict[str, str] | None) -> None:
    """Check schemas, row counts, image locations and checksums; exit 1 listing every problem.

    DATASET is a directory or a URL (s3://bucket/prefix, gs://...). On object storage each problem names the
    object's URL; sizes come from a listing, the checksums read every object whole (with --no-checksums: the
    tables' data pages and each image object's frames instead)."""
    from huron_data.format.validate import validate_dataset

    problems = validate_dataset(dataset, checksums=not no_checksums, storage_options=storage_options)
    if problems:
        for p in problems:
            click.echo(f"problem: {p}", err=True)
        click.echo(f"{dataset}: {len(problems)} problem(s)", err=True)
        sys.exit(1)
    click.echo(f"{dataset}: ok")
