"""Kill -9 at every commit point of every writing stage, then check old-or-new and that a rerun heals.

Each stage runs once on a tiny synthetic dataset with ``HURON_DATA_FAULT=log:...`` to count
its commit renames (N), then for every K = 1..N it runs again in a fresh copy with
``HURON_DATA_FAULT=rename:K``, which SIGKILLs it right before its K-th rename. After each
kill the dataset must read as the old state or the new one (``validate`` passes or names the
command to re-run; every listed episode is whole; every listed processor result is the new
one), and a rerun must give exactly what a clean run gives (tables equal, other files
byte-identical, manifest equal apart from times) and leave nothing behind.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import shutil
import signal
from pathlib import Path
from typing import Any

import pytest

from huron_data import Dataset
from huron_data.convert import convert
from huron_data.errors import DatasetError, ProcessingError
from huron_data.exports.foxglove import FoxgloveExportOptions, run_export_foxglove
from huron_data.exports.gnm import GnmExportOptions, run_export_gnm
from huron_data.format.io import FAULT_ENV
from huron_data.format.validate import validate_dataset
from huron_data.processors.chain import ChainOptions, run_chain
from huron_data.processors.graph import GraphOptions, run_graph
from huron_data.processors.pedestrians import PedestriansOptions, run_pedestrians
from huron_data.processors.tags import TagsOptions, run_tags
from huron_data.sim.synth import synthesize
from tests.snapshots import leftovers, snapshot

SMALL = {"spherical": (64, 32)}
STAGES = ("convert", "reconvert", "pedestrians", "tags", "chain", "rechain", "graph", "export", "foxglove")
EXPORTS = ("export", "foxglove")  # they write their own directory, never the dataset


def run_stage(stage: str, bags: list[str], root: Path, out: Path) -> None:
    """One run of ``stage``: here (the rerun, which must heal and complete) or in a child that a fault kills.

    ``root`` is the dataset, ``out`` the export (graph images, gnm).
    """
    if stage == "convert":
        assert convert(bags, root, progress=False).ok
    elif stage == "reconvert":  # the same recordings, with other options
        assert convert(bags, root, image_sizes=SMALL, progress=False).ok
    elif stage == "pedestrians":
        run_pedestrians(root, PedestriansOptions(detector="lidar"), progress=False).raise_for_failures()
    elif stage == "tags":
        run_tags(root, TagsOptions(camera="fisheye", tag_size=0.2), progress=False).raise_for_failures()
    elif stage == "chain":
        run_chain(root, ChainOptions(materialize=2), progress=False).raise_for_failures()
    elif stage == "rechain":  # over a chain made with other options
        run_chain(
            root, ChainOptions(materialize=5, seed=3, laps=True, max_range_m=3.0), progress=False
        ).raise_for_failures()
    elif stage == "graph":
        run_graph(root, GraphOptions(fps=1.0, export_dir=str(out)), progress=False).raise_for_failures()
    elif stage == "foxglove":
        report = run_export_foxglove(root, FoxgloveExportOptions(out=out), progress=False)
        report.raise_for_failures()
    else:
        run_export_gnm(root, GnmExportOptions(out=out), progress=False)


def _child(stage: str, bags: list[str], root: Path, out: Path, fault: str) -> None:
    os.environ[FAULT_ENV] = fault  # read at the child's first commit
    run_stage(stage, bags, root, out)


# children are forked from a server that imported the stages once: a kill costs no start-up
_SERVER = multiprocessing.get_context("forkserver")
_SERVER.set_forkserver_preload([__name__])


def run_with_fault(stage: str, bags: list[str], root: Path, out: Path, fault: str) -> int | None:
    """Run ``stage`` in a child process with ``HURON_DATA_FAULT=fault``; its exit code (-9: killed)."""
    child = _SERVER.Process(target=_child, args=(stage, bags, root, out, fault))
    child.start()
    child.join(300)
    assert child.exitcode in (0, -signal.SIGKILL), f"{stage} with {fault}: exit code {child.exitcode}"
    return child.exitcode


# --------------------------------------------------------------------------- snapshots


def _episode_files(state: dict[str, Any], eid: str) -> dict[str, Any]:
    """The files convert wrote for ``eid`` (processor outputs and their inventory left out)."""
    prefix = f"episodes/{eid}/"
    meta = state.get(prefix + "episode.json")
    if meta is None:
        return {}
    names = {*meta["files"], "episode.json"}
    return {k: v for k, v in state.items() if k.startswith(prefix) and k[len(prefix) :] in names}


def differs(a: Any, b: Any, where: str = "") -> list[str]:
    """Where two snapshots differ: file paths, and key paths inside JSON documents (for assertion messages)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return [d for k in sorted(a.keys() | b.keys()) for d in differs(a.get(k), b.get(k), f"{where}/{k}")]
    return [] if a == b else [f"{where}: {str(a)[:80]} != {str(b)[:80]}"]


# --------------------------------------------------------------------------- old or new


def names_a_rerun(problem: str) -> bool:
    return "re-run" in problem or "`huron-data " in problem


STAGE_TABLES = {
    "pedestrians": ("pedestrians", "detections"),
    "tags": ("tag_detections",),
    "graph": ("graph_nodes", "graph_edges", "graph_tags"),
}


def check_old_or_new(root: Path, old: dict[str, Any], new: dict[str, Any]) -> int:
    """The state a kill left reads as the old one or the new one (``old``/``new``: snapshots of the dataset);
    returns how many tables of unfinished results were there (each refused by the reader)."""
    if not (root / "manifest.json").is_file():
        return 0  # a new dataset killed before its first manifest: nothing yet
    problems = validate_dataset(root, checksums=False)  # the snapshots compare every byte
    assert all(names_a_rerun(p) for p in problems), problems
    now = snapshot(root)
    manifest = json.loads((root / "manifest.json").read_text())
    for eid, entry in manifest["episodes"].items():
        if entry["status"] != "complete":
            continue
        files = _episode_files(now, eid)
        assert files, f"episode {eid} is listed complete but its directory is gone"
        assert files in (_episode_files(old, eid), _episode_files(new, eid)), f"episode {eid} is neither old nor new"
    for name, entry in manifest["derived"].items():
        for eid in entry["episodes"]:
            for table in STAGE_TABLES.get(name, ()):
                rel = f"episodes/{eid}/{table}.parquet"
                assert now.get(rel) == new[rel], f"{name}: {rel} is listed done but is not the new result"
        if name == "chains":
            for t in ("chain_anchors", "chain_matches", "chain_pairs"):
                assert now.get(f"derived/{t}.parquet") == new[f"derived/{t}.parquet"]
    # a table of a result its stage did not finish is never served beside the result's other tables
    ds = Dataset(root)
    refused = 0
    for name, tables in STAGE_TABLES.items():
        listed = manifest["derived"].get(name, {}).get("episodes", {})
        for eid in ds.episode_ids:
            for table in tables:
                rel = f"episodes/{eid}/{table}.parquet"
                if eid not in listed and rel in now and now[rel] != old.get(rel):
                    with pytest.raises(DatasetError, match=f"part of an unfinished result.*huron-data {name}"):
                        ds.table(table, eid)
                    refused += 1
    if "chains" not in manifest["derived"]:
        for t in ("chain_anchors", "chain_matches", "chain_pairs"):
            rel = f"derived/{t}.parquet"
            if rel in now and now[rel] != old.get(rel):
                with pytest.raises(DatasetError, match="part of an unfinished result.*huron-data chain"):
                    ds.derived_table(t)
                refused += 1
    return refused


def check_export_old_or_new(out: Path, new: dict[str, Any]) -> None:
    """An export is complete and the new one, or says it is incomplete (its marker), or is not there yet;
    a graph export folder is whole (the new one) or absent."""
    marker = out / "huron_export.json"
    if marker.is_file():
        if json.loads(marker.read_text())["status"] == "complete":
            assert snapshot(out) == new
        return
    now = snapshot(out)
    for rel, value in now.items():
        assert new.get(rel) == value, rel
    for folder in {rel.split("/")[0] for rel in now}:
        assert {r for r in now if r.startswith(folder + "/")} == {r for r in new if r.startswith(folder + "/")}


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def recordings(tmp_path_factory) -> list[str]:
    rec = tmp_path_factory.mktemp("kill_rec")
    return [str(p) for p in synthesize(rec, episodes=2, minutes=0.1, seed=5, fmt="ros1", progress=False)]


@pytest.fixture(scope="module")
def converted(recordings, tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("kill_base") / "ds"
    assert convert(recordings, root, progress=False).ok
    return root


def _prepare(stage: str, converted: Path, root: Path, out: Path) -> None:
    """The old state: no output; and a new dataset (convert), a copy of the converted one, or it as is (export)."""
    shutil.rmtree(out, ignore_errors=True)
    if stage not in EXPORTS:
        shutil.rmtree(root, ignore_errors=True)
    if stage not in ("convert", *EXPORTS):
        shutil.copytree(converted, root)
    if stage == "rechain":
        run_chain(root, ChainOptions(materialize=2), progress=False).raise_for_failures()


@pytest.mark.parametrize("stage", STAGES)
def test_kill_at_every_commit_then_rerun(stage, recordings, converted, tmp_path):
    root = converted if stage in EXPORTS else tmp_path / "ds"
    out = tmp_path / "out"

    def state() -> tuple[dict[str, Any], dict[str, Any]]:
        dataset = snapshot(root) if stage not in EXPORTS and root.is_dir() else {}
        return dataset, snapshot(out) if out.is_dir() else {}

    _prepare(stage, converted, root, out)
    old, _ = state()
    log = tmp_path / "commits.log"
    assert run_with_fault(stage, recordings, root, out, f"log:{log}") == 0
    n = len(log.read_text().splitlines())
    assert n >= 3, log.read_text()
    new, new_out = state()
    assert not leftovers(root) and not (out.is_dir() and leftovers(out))

    refused = 0
    for k in range(1, n + 1):
        _prepare(stage, converted, root, out)
        code = run_with_fault(stage, recordings, root, out, f"rename:{k}")
        assert code == -signal.SIGKILL, f"{stage}: no commit {k} of {n}"
        if stage not in EXPORTS:
            refused += check_old_or_new(root, old, new)
        if out.is_dir():
            check_export_old_or_new(out, new_out)
        run_stage(stage, recordings, root, out)
        got, got_out = state()
        where = differs(got, new) + differs(got_out, new_out)
        assert not where, f"{stage}: the rerun after a kill at commit {k} of {n} differs: {where}"
        assert not leftovers(root) and not (out.is_dir() and leftovers(out)), f"{stage}: kill at commit {k} of {n}"
        if stage not in EXPORTS:
            assert validate_dataset(root, checksums=False) == []
    if stage in ("pedestrians", "graph"):  # several tables a result: some kill fell between two (the tiny
        # recordings chain to empty tables, the same in both chain runs: test_chain_synthetic checks that case)
        assert refused > 0, f"{stage}: no kill left a table of an unfinished result"
    if stage in EXPORTS:
        assert Dataset(converted).manifest.derived == {}  # an export never writes the dataset


def test_gnm_export_defaults_on_synthetic_data(converted, tmp_path):
    """The default rate follows the camera (3 Hz here): with 4 Hz every segment would be cut short."""
    report = run_export_gnm(converted, GnmExportOptions(out=tmp_path / "gnm"), progress=False)
    assert report.rate_hz == 3.0 and report.n_segments >= 2
    with pytest.raises(ProcessingError, match="no trajectory segment"):
        run_export_gnm(converted, GnmExportOptions(out=tmp_path / "gnm4", rate=4.0), progress=False)
