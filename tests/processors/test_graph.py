"""Topological graph of synthetic episodes: nodes 2 s apart, edges, AR association list, export."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from cli.main import cli
from huron_data.errors import ProcessingError
from huron_data.format.meta import GraphEpisodeResult, GraphSummary, ResultStamp
from huron_data.format.reader import Dataset
from huron_data.format.schema import schema_problems
from huron_data.processors.graph import GraphOptions, episode_graph, run_graph, write_graph
from huron_data.stage import OptionError
from tests.processors.test_chain_world import NO_TAGS_EPISODE, build_chain_world


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    return Dataset(build_chain_world(tmp_path_factory.getbasetemp() / "chain_world")["dataset"])


def test_nodes_are_two_seconds_apart_and_edges_link_them(ds):
    g = episode_graph(ds, "episode_000", fps=0.5)
    t = g.nodes["t_ns"].to_numpy()
    dt = np.diff(t) * 1e-9
    assert len(t) >= 25
    assert np.all(np.abs(dt - 2.0 * np.diff(g.nodes["step"].to_numpy())) <= 0.5 / 3.0 + 1e-3)
    assert np.median(dt) == pytest.approx(2.0, abs=0.02)
    assert g.edges.num_rows == len(t) - 1
    assert np.allclose(g.edges["dt_s"].to_numpy(), dt)
    assert (g.edges["target"].to_numpy() - g.edges["source"].to_numpy() == 1).all()
    frames = ds.frames("episode_000", "spherical")
    ft = dict(zip(frames["frame_index"].to_pylist(), frames["t_ns"].to_pylist()))
    assert all(ft[f] == tt for f, tt in zip(g.nodes["frame_index"].to_pylist(), t))
    faster = episode_graph(ds, "episode_000", fps=1.0)
    assert faster.nodes.num_rows == pytest.approx(2 * g.nodes.num_rows, abs=2)


def test_tag_associations_point_at_the_nearest_node(ds):
    g = episode_graph(ds, "episode_000")
    tags = g.tags
    assert tags.num_rows >= 1
    t_nodes = g.nodes["t_ns"].to_numpy()
    for row in tags.to_pylist():
        assert row["node"] == int(np.argmin(np.abs(t_nodes - row["t_ns"])))
        assert abs(row["node_dt_s"]) <= 2.0  # within one node period (the last node may precede the detection)
        T = np.asarray(row["T_base_tag"]).reshape(4, 4)
        assert np.allclose(T[:3, 3], [row["px"], row["py"], row["pz"]])
        assert 0.2 < np.hypot(row["px"], row["py"]) < 8.0
        assert 0.2 < row["pz"] < 0.8
    assert episode_graph(ds, NO_TAGS_EPISODE).tags.num_rows == 0


def test_graph_tables_are_stored_with_their_declared_schemas(ds):
    g = episode_graph(ds, "episode_001")
    write_graph(ds, g)
    for name, table in (("graph_nodes", g.nodes), ("graph_edges", g.edges), ("graph_tags", g.tags)):
        stored = ds.table(name, "episode_001")
        assert schema_problems(stored.schema, name) == []
        assert stored.equals(table)


def test_cli_exports_node_images_and_graph_json(ds, tmp_path):
    out = tmp_path / "topomap"
    args = ["graph", str(ds.root), "--episode", "episode_000", "--export-images", str(out), "--no-progress"]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    doc = json.loads((out / "episode_000" / "graph.json").read_text())
    assert {"nodes", "edges", "tags"} <= set(doc)
    assert len(doc["edges"]) == len(doc["nodes"]) - 1
    for n in doc["nodes"]:
        assert (out / "episode_000" / f"{n['node']}.jpg").read_bytes()[:2] == b"\xff\xd8"
    recorded = Dataset(ds.root).manifest.derived["graph"].result("episode_000", GraphEpisodeResult)
    assert recorded is not None and recorded.nodes == len(doc["nodes"]) and recorded.edges == len(doc["edges"])
    assert result.output.splitlines() == [
        f"episode_000: {recorded.nodes} nodes, {recorded.edges} edges, {recorded.tags} tag associations",
        f"node images and graph.json under {out}",
    ]


def test_missing_camera_is_a_processing_error(ds):
    with pytest.raises(ProcessingError, match="has no camera 'nope'"):
        episode_graph(ds, "episode_000", camera="nope")


def test_run_graph_skips_episodes_without_the_camera_and_those_already_built(ds, tmp_path):
    options = GraphOptions(episodes=("episode_000", "episode_001"))
    first = run_graph(ds.root, options, progress=False)
    assert first.ok and {r.episode_id for r in first.results} == set(options.episodes)
    counts = {r.episode_id: r.value for r in first.results}
    recorded = Dataset(ds.root).manifest.derived["graph"]
    runs = {eid: recorded.run_of(eid) for eid in recorded.episodes}
    for eid, c in counts.items():
        assert c.nodes == ds.table("graph_nodes", eid).num_rows == c.edges + 1
        assert c.table_rows() == {t: ds.table(t, eid).num_rows for t in ("graph_nodes", "graph_edges", "graph_tags")}
        assert recorded.episodes[eid] == {**c.to_json(), "options_key": options.key, "run": runs[eid]}
    again = run_graph(ds.root, options, progress=False)
    assert not again.done and {r.episode_id: r.value for r in again.skipped} == counts
    entry = Dataset(ds.root).manifest.derived["graph"]
    assert entry.options == {"fps": 0.5, "camera": "spherical", "detections": "auto"}
    assert entry.options_key == options.key
    assert {eid: entry.stamp(eid) for eid in entry.episodes} == {
        eid: ResultStamp(options.key, runs[eid]) for eid in counts
    }
    summary = entry.summary_as(GraphSummary)
    assert summary == again.summary and summary.episodes == len(counts)
    assert summary.nodes == sum(c.nodes for c in counts.values()) and summary.tags == sum(
        c.tags for c in counts.values()
    )
    out = tmp_path / "export"  # exporting still works for episodes already built
    run_graph(ds.root, GraphOptions(episodes=("episode_001",), export_dir=str(out)), progress=False)
    assert (out / "episode_001" / "graph.json").is_file()
    # a camera no episode has is an error listing the cameras (issue 11), not every episode "skipped"
    with pytest.raises(OptionError, match=r"GraphOptions\.camera: no episode has camera 'nope'; .*: spherical"):
        run_graph(ds.root, GraphOptions(camera="nope", episodes=("episode_000",)), progress=False)


def test_graph_option_errors_name_the_field():
    with pytest.raises(OptionError, match="fps: must be > 0") as err:
        GraphOptions(fps=0)
    assert err.value.option == "fps"
    with pytest.raises(OptionError) as err:
        GraphOptions(camera="")
    assert err.value.option == "camera"
    assert GraphOptions(export_dir="x", force=True, workers=2).key == GraphOptions().key  # how-fields
