"""The processors' results under ``derived``: one record class per JSON object, its keys in the manifest's order.

The key lists below are those the processors wrote before the records existed (a manifest made then reads and
writes back byte for byte); each record reads its own JSON back equal, a document without a key reads the
default, and a value of another type is one error naming the key.
"""

from __future__ import annotations

import json

import pytest

from huron_data.errors import DatasetError
from huron_data.format.meta import (
    CameraFrames,
    ChainEpisodeResult,
    ChainSummary,
    DerivedEntry,
    DetectionCounts,
    GraphEpisodeResult,
    GraphSummary,
    Manifest,
    PedestriansEpisodeResult,
    PedestriansSummary,
    Record,
    ResultStamp,
    TableIVMetrics,
    TagsEpisodeResult,
    TagsSummary,
    schema_problems,
)

PEDESTRIAN_RESULT = PedestriansEpisodeResult(
    tracks=4,
    track_seconds=12.5,
    rows=40,
    interactions=1,
    distance_sum=80.0,
    distance_n=40,
    area_sum=3000.0,
    area_n=2,
    offset_sum=30.0,
    offset_n=2,
    mean_distance_m=2.0,
    box_area_px2=1500.0,
    center_offset_px=15.0,
    sources=("spherical", "scan", "odometry"),
    detector="fused",
    image_detector="hog",
    tracks_from="fused: hog + LiDAR legs",
    lidar_detector=True,
    frame="odom",
    detections=DetectionCounts(camera=3, lidar=9),
    suppressed_static_tracks=2,
    camera_frames=CameraFrames(frames=10, detected=6, gated_out=4, passes=7),
)
RECORDS: dict[str, tuple[Record, list[str]]] = {
    "pedestrians result": (
        PEDESTRIAN_RESULT,
        [
            *("tracks", "track_seconds", "rows", "interactions", "distance_sum", "distance_n", "area_sum", "area_n"),
            *("offset_sum", "offset_n", "mean_distance_m", "box_area_px2", "center_offset_px", "sources", "detector"),
            *("image_detector", "tracks_from", "lidar_detector", "frame", "detections", "suppressed_static_tracks"),
            "camera_frames",
        ],
    ),
    "pedestrians summary": (
        PedestriansSummary(
            interactions=3,
            tracks=9,
            track_seconds=30.0,
            metrics=TableIVMetrics(2.1, None, 14.0),
            sources=("scan", "odometry"),
            tracks_from={"lidar: LiDAR legs": 2},
            episodes=2,
        ),
        ["interactions", "tracks", "track_seconds", "metrics", "sources", "tracks_from", "episodes"],
    ),
    "tags result": (
        TagsEpisodeResult(18, 5, 3, (2, 7), 1, {"9": 2}, 1, 0.4, 31.5, True),
        [
            *("frames", "detections", "frames_with_tags", "tags", "second_pass", "unsized", "dropped"),
            *("median_reprojection_px", "median_side_px", "base_frame"),
        ],
    ),
    "tags summary": (
        TagsSummary(3, 54, 5, (2, 7), 1, {"9": 2}, 1),
        ["episodes", "frames", "detections", "tags", "second_pass", "unsized", "dropped"],
    ),
    "graph result": (GraphEpisodeResult(15, 14, 1), ["nodes", "edges", "tags"]),
    "graph summary": (GraphSummary(3, 45, 42, 1), ["episodes", "nodes", "edges", "tags"]),
    "chain result": (ChainEpisodeResult(anchors=6), ["anchors"]),
    "chain skipped": (ChainEpisodeResult(skipped="no AR tag detections"), ["skipped"]),
    "chain summary": (
        ChainSummary(3, 6, 3, 3, 1, 417, 3, ("episode_000",), (), (2, 3, 8), "recorded", ""),
        [
            *("episodes", "anchors", "matches", "matches_with_pairs", "dropped_matches", "pairs_available", "pairs"),
            *("episodes_without_tags", "episodes_without_camera", "tags_in_one_episode", "detections", "tags_state"),
        ],
    ),
}


@pytest.mark.parametrize("name", list(RECORDS))
def test_a_record_writes_its_keys_in_order_and_reads_them_back(name):
    record, keys = RECORDS[name]
    doc = record.to_json()
    assert list(doc) == keys
    assert json.loads(json.dumps(doc)) == doc  # plain JSON: tuples as lists, records as objects
    assert type(record).from_json(doc) == record
    assert type(record).from_json({**doc, "options_key": "k", "run": "r", "newer": 1}) == record


def test_nested_records_and_sequences_are_json_objects_and_lists():
    doc = PEDESTRIAN_RESULT.to_json()
    assert doc["detections"] == {"camera": 3, "lidar": 9}
    assert doc["camera_frames"] == {"frames": 10, "detected": 6, "gated_out": 4, "passes": 7}
    assert doc["sources"] == ["spherical", "scan", "odometry"] and doc["image_detector"] == "hog"
    assert PEDESTRIAN_RESULT.table_rows() == {"pedestrians": 40, "detections": 12}
    assert ChainSummary(anchors=6, matches=3, pairs=9).table_rows() == {
        "chain_anchors": 6,
        "chain_matches": 3,
        "chain_pairs": 9,
    }


def test_a_key_a_document_lacks_reads_as_the_default():
    older = PedestriansEpisodeResult.from_json({"tracks": 2, "detections": {"camera": 1}})
    assert older.tracks == 2 and older.detections == DetectionCounts(camera=1, lidar=0)
    assert older.mean_distance_m is None and older.sources == () and older.camera_frames == CameraFrames()
    assert PedestriansSummary.from_json({}) == PedestriansSummary()
    assert PedestriansSummary().metrics == TableIVMetrics(None, None, None)


@pytest.mark.parametrize(
    ("kind", "doc", "message"),
    [
        (PedestriansEpisodeResult, {"rows": "x"}, "PedestriansEpisodeResult.rows: must be an integer, got 'x'"),
        (PedestriansEpisodeResult, {"rows": True}, "PedestriansEpisodeResult.rows: must be an integer, got True"),
        (
            PedestriansSummary,
            {"metrics": {"box_area_px2": "big"}},
            "PedestriansSummary.metrics.box_area_px2: must be a number, got 'big'",
        ),
        (PedestriansSummary, {"tracks_from": {"hog": 1.5}}, r"PedestriansSummary.tracks_from.hog: must be an integer"),
        (TagsSummary, {"tags": "2, 7"}, r"TagsSummary.tags: must be a list, got '2, 7'"),
        (TagsEpisodeResult, {"tags": [2, "7"]}, r"TagsEpisodeResult.tags\[1\]: must be an integer, got '7'"),
        (GraphEpisodeResult, [1, 2, 3], r"GraphEpisodeResult: must be a JSON object, got \[1, 2, 3\]"),
        (ChainSummary, {"detections": 3}, "ChainSummary.detections: must be a string, got 3"),
        (TagsEpisodeResult, {"base_frame": 1}, "TagsEpisodeResult.base_frame: must be true or false, got 1"),
    ],
)
def test_a_value_of_another_type_is_one_error_naming_the_key(kind, doc, message):
    with pytest.raises(DatasetError, match=message):
        kind.from_json(doc)


def test_an_integer_reads_as_a_float_field():
    assert PedestriansEpisodeResult.from_json({"track_seconds": 3}).track_seconds == 3.0
    assert isinstance(PedestriansEpisodeResult.from_json({"track_seconds": 3}).track_seconds, float)


def test_a_derived_entry_keeps_its_json_and_reads_it_typed(tmp_path):
    entry = DerivedEntry(options={"fps": 0.5}, options_key="abc")
    entry.put("run0", GraphEpisodeResult(3, 2, 0), ResultStamp("abc", "tok"))
    entry.put("run1", {"nodes": 1, "edges": 0, "tags": 1})
    entry.put_summary(GraphSummary(2, 4, 2, 1))
    assert entry.episodes == {
        "run0": {"nodes": 3, "edges": 2, "tags": 0, "options_key": "abc", "run": "tok"},
        "run1": {"nodes": 1, "edges": 0, "tags": 1},
    }
    assert entry.result("run0", GraphEpisodeResult) == GraphEpisodeResult(3, 2, 0)
    assert entry.result("run9", GraphEpisodeResult) is None
    assert list(entry.results(GraphEpisodeResult)) == ["run0", "run1"]
    assert entry.stamp("run0") == ResultStamp("abc", "tok") and entry.stamp("run1") == ResultStamp(None, None)
    assert entry.run_of("run0") == "tok" and entry.run_of("run1") is None and entry.run_of("run9") is None
    assert entry.summary_as(GraphSummary) == GraphSummary(2, 4, 2, 1) and entry.summary["nodes"] == 4
    assert entry.run_of(None) is None and entry.tables == []
    chains = DerivedEntry(extra={"tables": ["derived/chain_anchors.parquet"], "run": "t2"})
    assert chains.run_of(None) == "t2" and chains.tables == ["derived/chain_anchors.parquet"]
    entry.episodes["run0"]["nodes"] = "three"
    with pytest.raises(DatasetError, match="episodes.run0.nodes: must be an integer, got 'three'"):
        entry.result("run0", GraphEpisodeResult)
    with pytest.raises(DatasetError, match="summary.nodes: must be an integer"):
        DerivedEntry(summary={"nodes": None}).summary_as(GraphSummary)


def test_a_manifest_with_typed_results_validates_and_rewrites_byte_for_byte(tmp_path):
    m = Manifest()
    peds = DerivedEntry(options={"detector": "fused"}, options_key="k1")
    peds.put("run0", PEDESTRIAN_RESULT, ResultStamp("k1", "tok"))
    peds.put_summary(PedestriansSummary(episodes=1, tracks=4, sources=("scan",), tracks_from={"x": 1}))
    m.derived["pedestrians"] = peds
    m.derived["unknown"] = DerivedEntry(episodes={"run0": {"whatever": [1, {"a": None}]}}, summary={"n": 1})
    m.write(tmp_path)
    text = (tmp_path / "manifest.json").read_text()
    assert schema_problems(json.loads(text)) == []
    back = Manifest.load(tmp_path)
    assert back.derived["pedestrians"].result("run0", PedestriansEpisodeResult) == PEDESTRIAN_RESULT
    assert back.derived["unknown"].episodes == {"run0": {"whatever": [1, {"a": None}]}}  # kept as it was
    back.write(tmp_path)
    again = (tmp_path / "manifest.json").read_text()
    strip = [line for line in text.splitlines() if "updated_ns" not in line]
    assert [line for line in again.splitlines() if "updated_ns" not in line] == strip
