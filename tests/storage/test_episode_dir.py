"""The optional ``dir`` of an episode's manifest entry (where the write side on object storage will put a
re-conversion): absent it reads as ``episodes/<id>`` and changes no byte; present, every reader and validate look
there; a value that leaves ``episodes/`` is refused."""

from __future__ import annotations

import json
import re
import shutil

import pytest

from huron_data.errors import DatasetError
from huron_data.format.layout import EPISODE_DIR_PATTERN, episode_rel_dir
from huron_data.format.meta import EpisodeMeta, Manifest
from huron_data.format.reader import Dataset
from huron_data.format.validate import validate_dataset
from huron_data.resources import manifest_schema_path


def test_the_schema_declares_the_pattern_the_layout_checks():
    schema = json.loads(manifest_schema_path().read_text())
    assert schema["$defs"]["complete"]["properties"]["dir"]["pattern"] == EPISODE_DIR_PATTERN
    assert "dir" not in schema["$defs"]["complete"]["required"]
    assert (
        episode_rel_dir("run0") == "episodes/run0" and episode_rel_dir("run0", "episodes/run0.r2") == "episodes/run0.r2"
    )
    for bad in ("episodes/../x", "episodes", "other/run0", "/episodes/run0", "episodes/run0/..", "episodes//run0"):
        assert not re.match(EPISODE_DIR_PATTERN, bad), bad
        with pytest.raises(DatasetError, match=f"its directory {re.escape(repr(bad))} .* is not below episodes/"):
            episode_rel_dir("run0", bad)


def test_without_dir_an_entry_reads_and_writes_as_before(local_dataset):
    text = (local_dataset / "manifest.json").read_text()
    doc = json.loads(text)
    assert all("dir" not in e for e in doc["episodes"].values())  # convert writes none
    manifest = Manifest.load(local_dataset)
    assert all(e.dir is None for e in manifest.complete.values())
    assert [e.to_json() for e in manifest.complete.values()] == [doc["episodes"][k] for k in sorted(manifest.complete)]
    meta = manifest.complete["run0"]
    assert EpisodeMeta.from_json(meta.to_json()) == meta and "dir" not in meta.to_json()
    moved = EpisodeMeta.from_json({**meta.to_json(), "dir": "episodes/run0.r2"})
    assert moved.dir == "episodes/run0.r2" and moved.to_json() == {**meta.to_json(), "dir": "episodes/run0.r2"}


def test_a_local_dataset_reads_and_validates_an_episode_where_its_entry_says(local_dataset, tmp_path):
    root = tmp_path / "ds"
    shutil.copytree(local_dataset, root)
    (root / "episodes" / "run0").rename(root / "episodes" / "run0.r2")
    for path, at in ((root / "manifest.json", ("episodes", "run0")), (root / "episodes/run0.r2/episode.json", ())):
        doc = json.loads(path.read_text())
        entry = doc
        for key in at:
            entry = entry[key]
        entry["dir"] = "episodes/run0.r2"
        path.write_text(json.dumps(doc, indent=2))
    moved, before = Dataset(root), Dataset(local_dataset)
    assert moved.episode_dir("run0") == root / "episodes" / "run0.r2"
    assert moved.episode_location("run0").url == str(root / "episodes" / "run0.r2")
    assert moved.table("scan", "run0").num_rows == before.table("scan", "run0").num_rows == 200
    assert moved.image("run0", "spherical", 2) == before.image("run0", "spherical", 2)
    assert validate_dataset(root) == []  # its directory is no unlisted episode: its entry names it


def test_a_dir_outside_episodes_is_refused_by_the_schema(local_dataset, tmp_path):
    root = tmp_path / "ds"
    shutil.copytree(local_dataset, root)
    doc = json.loads((root / "manifest.json").read_text())
    doc["episodes"]["run0"]["dir"] = "../elsewhere"
    (root / "manifest.json").write_text(json.dumps(doc))
    with pytest.raises(
        DatasetError, match=r"does not match the manifest schema: episodes/run0: .*'dir': '\.\./elsewhere'"
    ):
        Dataset(root)
