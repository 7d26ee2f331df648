"""A full disk: one clear line naming the path and the space needed, nothing half-written listed, and a
rerun after freeing space completes. The disk is a small tmpfs (mounting needs root; skipped elsewhere)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cli.main import main
from huron_data import Dataset
from huron_data.convert import convert
from huron_data.errors import DiskFullError
from huron_data.format.io import write_json_atomic
from huron_data.format.validate import validate_dataset
from tests.bagfactory import BagSpec, write_ros1_bag

T0 = 1_700_000_000_000_000_000


@pytest.fixture(scope="module")
def recordings(tmp_path_factory) -> tuple[list[Path], int]:
    """Three recordings, and the size of one converted episode."""
    d = tmp_path_factory.mktemp("disk_rec")
    spec = {"duration_s": 8, "cam_fps": 10, "image_size": (640, 320)}
    paths = [write_ros1_bag(d / f"r{i}.bag", BagSpec(start_ns=T0 + i * 10**12, **spec)) for i in range(3)]
    probe = d / "probe"
    assert convert(paths[:1], probe, progress=False).ok
    size = sum(p.stat().st_size for p in (probe / "episodes").rglob("*") if p.is_file())
    return paths, size


def run_cli(args, capsys):
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


def one_line(err: str) -> str:
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    return lines[0]


@pytest.mark.parametrize("workers", [1, 2])
def test_convert_onto_a_full_disk_is_one_line_and_a_rerun_completes(recordings, small_disk, capsys, workers):
    paths, episode = recordings
    disk = small_disk(int(episode * 1.6) + 64 * 1024)
    out = disk.path / "ds"
    code, _, err = run_cli(["convert", *paths, "-o", out, "-q", "--workers", workers], capsys)
    line = one_line(err)
    assert code == 1, err
    assert "no space left" in line and str(disk.path) in line and "needed" in line and "free" in line, line
    # nothing half-written is listed: what the manifest lists is whole
    if (out / "manifest.json").is_file():
        assert len(Dataset(out).episode_ids) < 3
        problems = validate_dataset(out)
        assert problems == [], problems
    disk.grow(episode * 6 + 1024 * 1024)
    code, text, err = run_cli(["convert", *paths, "-o", out, "-q", "--workers", workers], capsys)
    assert code == 0, err
    assert Dataset(out).episode_ids == ["r0", "r1", "r2"]
    problems = validate_dataset(out)
    assert problems == [], problems
    assert not (out / ".staging").exists() or not any((out / ".staging").iterdir())


def test_graph_image_export_onto_a_full_disk(recordings, small_disk, tmp_path, capsys):
    paths, _ = recordings
    ds = tmp_path / "ds"
    assert convert(paths[:2], ds, progress=False).ok
    disk = small_disk(16 * 1024)
    images = disk.path / "graph"
    code, _, err = run_cli(["graph", ds, "--fps", "2", "--export-images", images, "--no-progress"], capsys)
    line = one_line(err)
    assert code == 1 and "no space left" in line and str(disk.path) in line and "needed" in line, line
    assert not [p for p in images.rglob("*.jpg")] or all(
        (p.parent / "graph.json").is_file() for p in images.rglob("*.jpg")
    )  # an exported folder is whole or absent
    disk.grow(8 * 1024 * 1024)
    code, _, err = run_cli(["graph", ds, "--fps", "2", "--export-images", images, "--no-progress"], capsys)
    assert code == 0, err
    for eid in ("r0", "r1"):
        doc = json.loads((images / eid / "graph.json").read_text())
        assert len(list((images / eid).glob("*.jpg"))) == len(doc["nodes"]) > 0
    assert validate_dataset(ds) == []


def test_a_full_disk_at_a_manifest_write_names_the_file(small_disk):
    disk = small_disk(64 * 1024)
    (disk.path / "filler").write_bytes(b"x" * (64 * 1024 - 4096))
    with pytest.raises(DiskFullError, match=r"manifest.json.*about .* needed, .* free"):
        write_json_atomic(disk.path / "manifest.json", {"episodes": {str(i): "x" * 100 for i in range(200)}})
    assert sorted(p.name for p in disk.path.iterdir()) == ["filler"]  # no temporary file left
