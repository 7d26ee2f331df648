"""Typed metadata: every key round-trips, the declared schema and the version policy guard what is read."""

from __future__ import annotations

import json

import pytest

from huron_data.errors import DatasetError
from huron_data.format.meta import (
    CameraMeta,
    Counts,
    DerivedEntry,
    EpisodeMeta,
    Extrinsics,
    FailedEpisode,
    FileEntry,
    Manifest,
    RoleMeta,
    SourceDigest,
    schema_problems,
)
from huron_data.format.versions import DATASET, SIMULATION, DocumentFormat

XXH = "0" * 32


def _episode(eid: str = "run_a", frames: int = 30) -> EpisodeMeta:
    return EpisodeMeta(
        episode_id=eid,
        kind="ros1",
        start_ns=1_000_000_000,
        end_ns=61_000_000_000,
        distance_m=12.5,
        roles={"odometry": RoleMeta("/odom", "nav_msgs/msg/Odometry", "name")},
        counts=Counts(tables={"odometry": 600, "scan": 300}, frames={"spherical": frames}),
        cameras={
            "spherical": CameraMeta(
                "equirectangular",
                960,
                480,
                "theta_link",
                topic="/theta",
                file="images/s.mcap",
                small_size=(256, 128),
                mount_height_m=0.35,
                extra={"note": "kept"},
            )
        },
        tables=["frames", "odometry", "scan"],
        extrinsics=Extrinsics(
            "profile",
            "base_link",
            [{"parent": "base_link", "child": "laser", "xyz": [0, 0, 0.2], "quat": [0, 0, 0, 1]}],
        ),
        options={"jpeg_quality": 90},
        labels={"environment": "hall"},
        sources=[SourceDigest("/data/a.bag", "a.bag", 123, 5, XXH, "f" * 64)],
        task_key="k",
        files={"odometry.parquet": FileEntry(10, XXH)},
        seconds=1.5,
    )


def test_episode_meta_round_trips_through_json():
    meta = _episode()
    doc = json.loads(json.dumps(meta.to_json()))
    assert doc["duration_s"] == 60.0 and doc["counts"] == {
        "tables": {"odometry": 600, "scan": 300},
        "frames": {"spherical": 30},
    }
    back = EpisodeMeta.from_json(doc)
    assert back == meta
    assert back.cameras["spherical"].small_size == (256, 128) and back.cameras["spherical"].extra == {"note": "kept"}
    assert back.counts.rows("bumper") == 0 and back.counts.rows("scan") == 300


def test_manifest_summarizes_writes_and_loads(tmp_path):
    m = Manifest(profile="huron")
    m.episodes["run_a"] = _episode("run_a", 30)
    m.episodes["run_b"] = _episode("run_b", 12)
    m.episodes["bad"] = FailedEpisode("bad", "no roles", task_key="x")
    m.derived["pedestrians"] = DerivedEntry(
        {"detector": "lidar"}, "abc", {"run_a": {"tracks": 3}}, {"tracks": 3}, extra={"seed": 1}
    )
    m.summarize()
    assert m.counts.episodes == 2 and m.counts.failed == 1 and m.counts.frames == {"spherical": 42}
    assert m.counts.hours == pytest.approx(120 / 3600) and m.counts.km == pytest.approx(0.025)
    m.write(tmp_path)
    doc = json.loads((tmp_path / "manifest.json").read_text())
    assert schema_problems(doc) == []
    assert doc["format"] == "huron-dataset" and doc["format_version"] == DATASET.current
    back = Manifest.load(tmp_path)
    assert back.complete_ids == ["run_a", "run_b"] and list(back.failed) == ["bad"]
    assert back.derived["pedestrians"].extra == {"seed": 1} and back.episodes["run_a"] == m.episodes["run_a"]


def test_a_manifest_that_breaks_its_schema_is_named_with_the_field(tmp_path):
    m = Manifest()
    m.episodes["run_a"] = _episode()
    m.write(tmp_path)
    doc = json.loads((tmp_path / "manifest.json").read_text())
    del doc["episodes"]["run_a"]["task_key"]
    doc["episodes"]["run_a"]["counts"]["frames"]["spherical"] = "many"
    (tmp_path / "manifest.json").write_text(json.dumps(doc))
    with pytest.raises(DatasetError, match=r"manifest.json does not match the manifest schema: episodes/run_a"):
        Manifest.load(tmp_path)


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        (
            {"format": "huron-dataset", "format_version": 1},
            r"is huron-dataset version 1; huron-data .* reads v2: re-convert",
        ),
        (
            {"format": "huron-dataset", "format_version": 99},
            r"huron-dataset v99, newer than huron-data .* upgrade with `pip install -U",
        ),
        ({"format": "something-else"}, r"is not a huron-dataset document \(field 'format' is 'something-else'"),
        ([], r"is not a huron-dataset document"),
    ],
)
def test_the_version_policy_names_what_it_found_and_what_it_reads(tmp_path, doc, message):
    (tmp_path / "manifest.json").write_text(json.dumps(doc))
    with pytest.raises(DatasetError, match=message):
        Manifest.load(tmp_path)


def test_missing_and_foreign_directories_say_what_to_do(tmp_path):
    with pytest.raises(DatasetError, match="does not exist; create it with `huron-data convert"):
        Manifest.load(tmp_path / "nope")
    with pytest.raises(DatasetError, match="is not a huron-data dataset"):
        Manifest.load(tmp_path)
    (tmp_path / "manifest.json").write_text("{not json")
    with pytest.raises(DatasetError, match="unreadable or not JSON"):
        Manifest.load(tmp_path)


def test_one_policy_for_every_document_kind():
    fmt = DocumentFormat("huron-thing", 3, frozenset({2, 3}), "rebuild it")
    assert fmt.check(fmt.stamp(), "x.json") == 3
    assert fmt.check({"format": "huron-thing", "format_version": 2}, "x.json") == 2
    with pytest.raises(DatasetError, match="x.json is huron-thing version True; .* reads v2, v3: rebuild it"):
        fmt.check({"format": "huron-thing", "format_version": True}, "x.json")
    assert SIMULATION.stamp() == {"format": "huron-sim", "format_version": 1}


def test_episode_json_errors_name_the_file(tmp_path):
    path = tmp_path / "episode.json"
    with pytest.raises(DatasetError, match="episode.json is missing or unreadable"):
        EpisodeMeta.load(path)
    path.write_text(json.dumps({"episode_id": "x"}))
    with pytest.raises(DatasetError, match=r"episode.json is missing or unreadable \(KeyError"):
        EpisodeMeta.load(path)
