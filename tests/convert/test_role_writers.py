"""A new role written against the public API alone: one writer class, one declared table, one registry line.

This is what adding a role costs: a ``notes`` role (``std_msgs/String``) in a custom
profile, a writer that fills a ``notes`` table declared through the schema hook, and a
real bag written with rosbags that has the topic.
"""

from __future__ import annotations

import pyarrow.parquet as pq
import pytest
import yaml
from rosbags.rosbag1 import Writer
from rosbags.typesys import Stores

from huron_data import Dataset
from huron_data.convert import ROLE_WRITERS, RoleWriter, convert, register_role_writer
from huron_data.convert.roles import CameraWriter, stream_tables
from huron_data.errors import SchemaError, UsageError
from huron_data.format.schema import load_table_spec, register_table_spec, table_spec
from huron_data.format.validate import validate_dataset
from huron_data.readers import Message, shipped_typestore
from huron_data.resources import profile_path
from tests.bagfactory import T0, make_odom

NOTES_TABLE = """
name: notes
description: Free-text notes an operator typed during the run.
fields:
  - {name: t_ns, type: int64, unit: ns, description: log time}
  - {name: text, type: string, description: the note}
"""

NOTES = ["start", "door open", "crowd ahead", "stop"]


class NotesWriter(RoleWriter):
    table = "notes"

    def add(self, msg: Message) -> int | None:
        self.rows.append({"t_ns": msg.t_ns, "text": self.decode(msg).data})
        return None


@pytest.fixture
def notes_role(tmp_path):
    (tmp_path / "notes.yaml").write_text(NOTES_TABLE)
    register_table_spec(load_table_spec(tmp_path / "notes.yaml"))
    register_role_writer("notes", NotesWriter)
    yield
    ROLE_WRITERS.pop("notes")


def _profile_with_notes(tmp_path):
    doc = yaml.safe_load(profile_path("huron").read_text())
    doc["roles"]["notes"] = {"kind": "other", "topics": ["/notes"], "types": ["std_msgs/msg/String"]}
    path = tmp_path / "with_notes.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def _bag_with_notes(path):
    ts = shipped_typestore(Stores.ROS1_NOETIC)
    with Writer(path) as w:
        odom = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
        notes = w.add_connection("/notes", "std_msgs/msg/String", typestore=ts)
        for i in range(20):
            t_ns = T0 + i * 50_000_000
            w.write(odom, t_ns, ts.serialize_ros1(make_odom(ts, i, True), "nav_msgs/msg/Odometry"))
            if i % 5 == 0:
                msg = ts.types["std_msgs/msg/String"](data=NOTES[i // 5])
                w.write(notes, t_ns + 1, ts.serialize_ros1(msg, "std_msgs/msg/String"))
    return path


def test_a_new_role_writer_converts_a_real_bag(tmp_path, notes_role):
    bag = _bag_with_notes(tmp_path / "walk.bag")
    report = convert([bag], tmp_path / "ds", profile=str(_profile_with_notes(tmp_path)), progress=False)
    assert report.ok, [r.reason for r in report.failed]
    ds = Dataset(tmp_path / "ds")
    meta = ds.episode_meta("walk")
    assert meta.roles["notes"].topic == "/notes" and meta.roles["notes"].how == "name"
    assert "notes" in meta.tables and meta.counts.rows("notes") == 4 and meta.counts.rows("odometry") == 20
    notes = pq.read_table(ds.episode_dir("walk") / "notes.parquet")
    assert notes.to_pydict() == {"t_ns": [T0 + i * 250_000_000 + 1 for i in range(4)], "text": NOTES}
    assert ds.table("notes", "walk").num_rows == 4
    assert validate_dataset(ds.root) == []  # the registered declaration is checked like a shipped one


def test_registering_needs_a_writer_class_and_a_declared_table():
    class Undeclared(RoleWriter):
        table = "no_such_table"

        def add(self, msg: Message) -> int | None:
            return None

    with pytest.raises(UsageError, match="no declared table schema 'no_such_table'"):
        register_role_writer("mystery", Undeclared)
    with pytest.raises(UsageError, match="must be a RoleWriter subclass"):
        register_role_writer("mystery", dict)  # type: ignore[arg-type]
    assert "mystery" not in ROLE_WRITERS
    with pytest.raises(SchemaError, match="declared by huron-data"):
        register_table_spec(table_spec("odometry"))


def test_every_built_in_stream_table_has_its_count_column():
    declared = set(table_spec("episodes").names)
    assert stream_tables() == ["odometry", "scan", "bumper", "ar_detections", "cmd_vel", "actions"]
    assert all(f"n_{t}" in declared for t in stream_tables())
    assert [r for r, w in ROLE_WRITERS.items() if issubclass(w, CameraWriter)] == ["spherical", "fisheye"]
