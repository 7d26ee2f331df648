"""Declared schemas: type strings (map<K, V> included), extension tables, and checking written tables."""

from __future__ import annotations

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from huron_data.errors import SchemaError
from huron_data.format.schema import (
    check_table,
    empty_table,
    load_table_spec,
    register_table_spec,
    schema_problems,
    table_spec,
)


def test_episodes_declares_frames_per_camera_as_a_map(tmp_path):
    schema = table_spec("episodes").arrow_schema()
    assert schema.field("n_frames").type == pa.map_(pa.string(), pa.int64())
    assert "n_ar_detections" in schema.names and "n_frames_spherical" not in schema.names
    row = {f.name: None for f in schema}
    row.update(
        episode_id="e",
        sources=["e.bag"],
        start_ns=0,
        end_ns=1,
        duration_s=1e-9,
        distance_m=0.0,
        n_odometry=1,
        n_scan=2,
        n_bumper=3,
        n_ar_detections=4,
        n_cmd_vel=5,
        n_actions=0,
        n_frames={"spherical": 6, "fisheye": 7},
        labels_json="{}",
    )
    table = pa.Table.from_pylist([row], schema=schema)
    check_table(table, "episodes")
    pq.write_table(table, tmp_path / "episodes.parquet")
    back = pq.read_table(tmp_path / "episodes.parquet")  # the map's entries field is renamed on the way
    assert schema_problems(back.schema, "episodes") == []
    assert dict(back["n_frames"][0].as_py()) == {"spherical": 6, "fisheye": 7}


def test_a_map_of_other_types_is_a_mismatch():
    bad = pa.schema([pa.field("n_frames", pa.map_(pa.string(), pa.int32()))])
    problems = schema_problems(bad, "episodes")
    assert "table 'episodes' column 'n_frames' is map<string, int32>, declared map<string, int64>" in problems


@pytest.mark.parametrize(
    ("type_str", "match"),
    [("map<string>", r"needs a key and a value type"), ("dict<string, int64>", r"unknown type string 'dict<")],
)
def test_bad_type_strings_name_themselves(tmp_path, type_str, match):
    path = tmp_path / "odd.yaml"
    path.write_text(f"name: odd\nfields:\n  - {{name: a, type: '{type_str}'}}\n")
    with pytest.raises(SchemaError, match=match):
        load_table_spec(path)


def test_extension_tables_are_declared_through_the_hook(tmp_path):
    path = tmp_path / "weather.yaml"
    path.write_text(
        "name: weather\nfields:\n  - {name: t_ns, type: int64}\n  - {name: rain, type: 'map<string, float64>'}\n"
    )
    register_table_spec(load_table_spec(path))
    assert table_spec("weather").names == ["t_ns", "rain"]
    assert empty_table("weather").schema.field("rain").type == pa.map_(pa.string(), pa.float64())
    with pytest.raises(SchemaError, match="'frames' is declared by huron-data"):
        register_table_spec(table_spec("frames"))
    unreadable = tmp_path / "broken.yaml"
    unreadable.write_text("name: broken\n")
    with pytest.raises(SchemaError, match=r"broken\.yaml is unreadable \(KeyError"):
        load_table_spec(unreadable)
