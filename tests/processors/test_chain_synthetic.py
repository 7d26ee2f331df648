"""Trajectory chaining on synthetic recordings with ground truth (AR noise, odometry drift)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest
from click.testing import CliRunner

from cli.main import cli
from huron_data.errors import ProcessingError, UsageError
from huron_data.format.meta import ChainEpisodeResult, ChainSummary
from huron_data.format.reader import Dataset
from huron_data.format.schema import schema_problems
from huron_data.geometry import se2_relative, se2_to_se3, se3_inverse, se3_to_se2, wrap_angle
from huron_data.processors.chain import (
    ChainIndex,
    ChainOptions,
    compute_chain,
    episode_anchors,
    match_anchors,
    plot_chain,
    run_chain,
    stored_chain,
)
from huron_data.processors.chain.anchors import anchors_table
from huron_data.runner import LocalExecutor
from huron_data.stage import OptionError
from tests.processors.test_chain_world import NO_TAGS_EPISODE, build_chain_world, true_T_gt

MATERIALIZE = 20
OPTIONS = ChainOptions(materialize=MATERIALIZE, seed=1)


@pytest.fixture(scope="session")
def world(tmp_path_factory):
    paths = build_chain_world(tmp_path_factory.getbasetemp() / "chain_world")
    report = run_chain(paths["dataset"], OPTIONS, progress=False)
    return {"ds": Dataset(paths["dataset"]), "synth": paths["synth"], "summary": report.summary, "report": report}


def _pairs(ds):
    return ds.derived_table("chain_pairs")


def test_materialized_T_gt_matches_the_ground_truth(world):
    p = _pairs(world["ds"])
    assert p.num_rows >= 50, world["summary"]
    est = np.stack([p[c].to_numpy() for c in ("x", "y", "yaw")], axis=-1)
    true = true_T_gt(
        world["synth"],
        p["current_episode_id"].to_pylist(),
        p["current_t_ns"].to_numpy(),
        p["goal_episode_id"].to_pylist(),
        p["goal_t_ns"].to_numpy(),
    )
    pos_err = np.hypot(est[:, 0] - true[:, 0], est[:, 1] - true[:, 1])
    yaw_err = np.degrees(np.abs(wrap_angle(est[:, 2] - true[:, 2])))
    assert np.median(pos_err) <= 0.10, f"median position error {np.median(pos_err):.3f} m"
    assert np.median(yaw_err) <= 2.0, f"median yaw error {np.median(yaw_err):.2f} deg"
    assert np.percentile(pos_err, 95) <= 0.30 and np.percentile(yaw_err, 95) <= 5.0


def test_no_pair_has_its_subgoal_behind(world):
    ds = world["ds"]
    p = _pairs(ds)
    assert pc.min(p["x"]).as_py() > 0.0
    true = true_T_gt(
        world["synth"],
        p["current_episode_id"].to_pylist(),
        p["current_t_ns"].to_numpy(),
        p["goal_episode_id"].to_pylist(),
        p["goal_t_ns"].to_numpy(),
    )
    assert true[:, 0].min() > -0.10
    batch = ChainIndex.from_dataset(ds).sample_batch(20_000, np.random.default_rng(3))
    assert batch["T_gt_xyyaw"][:, 0].min() > 0.0
    assert (batch["current_frame"] >= 0).all() and (batch["goal_frame"] >= 0).all()


def test_episode_without_ar_tags_is_reported_and_skipped(world):
    ds = world["ds"]
    assert world["summary"].episodes_without_tags == (NO_TAGS_EPISODE,)
    entry = ds.manifest.derived["chains"]
    assert entry.summary_as(ChainSummary) == world["summary"]
    assert entry.summary["episodes_without_tags"] == [NO_TAGS_EPISODE]  # the manifest's JSON
    assert entry.result(NO_TAGS_EPISODE, ChainEpisodeResult) == ChainEpisodeResult(skipped="no AR tag detections")
    assert entry.episodes[NO_TAGS_EPISODE] == {"skipped": "no AR tag detections"}
    report = world["report"]
    assert [(r.episode_id, r.reason) for r in report.skipped] == [(NO_TAGS_EPISODE, "no AR tag detections")]
    assert len(report.done) == 2 and all(r.value.anchors > 0 for r in report.done) and report.ok
    assert {eid: entry.episodes[eid] for eid in entry.episodes if eid != NO_TAGS_EPISODE} == {
        r.episode_id: {"anchors": r.value.anchors} for r in report.done
    }
    assert report.notes()[0] == f"episode {NO_TAGS_EPISODE}: no AR tag detections, skipped"
    anchors = ds.derived_table("chain_anchors")
    assert NO_TAGS_EPISODE not in set(anchors["episode_id"].to_pylist())
    assert len(set(anchors["episode_id"].to_pylist())) == 2
    args = ["chain", str(ds.root), "--materialize", str(MATERIALIZE), "--seed", "1", "--no-progress"]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    assert f"episode {NO_TAGS_EPISODE}: no AR tag detections, skipped" in result.output
    assert Dataset(ds.root).derived_table("chain_pairs").equals(_pairs(ds))


def test_tag_seen_in_one_episode_only_gives_no_match_and_no_error(world):
    ds = world["ds"]
    anchors = ds.derived_table("chain_anchors")
    matches = ds.derived_table("chain_matches")
    lonely = world["summary"].tags_in_one_episode
    assert lonely, "the synthetic world should have a tag seen by one episode only"
    assert not set(lonely) & set(matches["tag_id"].to_pylist())
    one = anchors.filter(pc.equal(anchors["episode_id"], "episode_000"))
    one = anchors_table({c: one[c].to_pylist() for c in one.column_names if c != "anchor_id"})
    assert len(match_anchors(one, {}, ChainOptions())) == 0
    none = match_anchors(one, {}, ChainOptions()).columns | {"match_id": np.zeros(0)}
    with pytest.raises(ProcessingError, match="no chained pairs"):
        ChainIndex.from_tables(ds.episode_ids, one, none, {}, ChainOptions()).sample_batch(4)


def test_stored_tables_match_their_declared_schemas(world):
    ds = world["ds"]
    for name in ("chain_anchors", "chain_matches", "chain_pairs"):
        assert schema_problems(ds.derived_table(name).schema, name) == []
    p = _pairs(ds)
    T = np.asarray(p["T_gt"].combine_chunks().flatten().to_numpy()).reshape(-1, 4, 4)
    xyyaw = np.stack([p[c].to_numpy() for c in ("x", "y", "yaw")], axis=-1)
    assert np.allclose(T, se2_to_se3(xyyaw))
    entry = ds.manifest.derived["chains"]
    assert entry.options == OPTIONS.to_json() and entry.options_key == OPTIONS.key
    summary = entry.summary_as(ChainSummary)
    assert summary.pairs == p.num_rows and summary.anchors == ds.derived_table("chain_anchors").num_rows
    assert summary.table_rows() == {
        t: ds.derived_table(t).num_rows for t in ("chain_anchors", "chain_matches", "chain_pairs")
    }
    assert list(entry.episodes) == ds.episode_ids
    assert entry.extra["tables"] == [f"derived/{t}.parquet" for t in ("chain_anchors", "chain_matches", "chain_pairs")]


def _frame_poses(ds, episode, camera):
    f = ds.frames(episode, camera)
    return dict(zip(f["frame_index"].to_pylist(), np.stack([f[c].to_numpy() for c in ("x", "y", "yaw")], axis=-1)))


def test_sampler_equals_the_materialized_formula(world):
    ds = world["ds"]
    assert stored_chain(ds, OPTIONS) is not None
    assert stored_chain(ds, ChainOptions()) is not None  # materialize and seed do not change anchors or matches
    assert stored_chain(ds, ChainOptions(nm=10)) is None
    index = ChainIndex.from_dataset(ds, nm=18, rate=3.0, camera="spherical")
    matches, anchors = ds.derived_table("chain_matches"), ds.derived_table("chain_anchors")
    T_mc_all = np.asarray(anchors["T_base_tag"].combine_chunks().flatten().to_numpy()).reshape(-1, 4, 4)
    poses = {e: _frame_poses(ds, e, "spherical") for e in index.episodes if e != NO_TAGS_EPISODE}
    b = index.sample_batch(300, np.random.default_rng(7))
    assert b["T_gt"].shape == (300, 4, 4) and b["T_gt_xyyaw"].shape == (300, 3)
    assert b["current_episode_idx"].dtype == np.int32 and b["goal_episode_idx"].dtype == np.int32
    for i in range(300):
        m = matches.slice(int(b["match_id"][i]), 1).to_pylist()[0]
        ce, ge = index.episodes[b["current_episode_idx"][i]], index.episodes[b["goal_episode_idx"][i]]
        assert (ce, ge) == (m["current_episode_id"], m["goal_episode_id"])
        T_oc = se2_to_se3(se2_relative(poses[ce][int(b["current_frame"][i])], poses[ce][m["current_frame"]]))
        T_og = se2_to_se3(se2_relative(poses[ge][m["goal_frame"]], poses[ge][int(b["goal_frame"][i])]))
        T_cg_3d = T_mc_all[m["current_anchor_id"]] @ se3_inverse(T_mc_all[m["goal_anchor_id"]])
        T_cg = se2_to_se3(se3_to_se2(T_cg_3d)[0])
        T_gt = T_oc @ T_cg @ T_og
        assert np.allclose(b["T_gt"][i], T_gt, atol=1e-9)
        assert np.allclose(b["T_gt_xyyaw"][i], se3_to_se2(T_gt)[0], atol=1e-9)
    p = _pairs(ds)
    mat = index._compose(p["match_id"].to_numpy(), p["n_cr"].to_numpy(), p["n_gr"].to_numpy())
    assert np.allclose(mat, np.stack([p[c].to_numpy() for c in ("x", "y", "yaw")], axis=-1), atol=1e-12)
    cur = index.cur_frames[index.match_cur[p["match_id"].to_numpy()], p["n_cr"].to_numpy()]
    assert np.array_equal(cur, p["current_frame"].to_numpy())
    one = index.sample(np.random.default_rng(0))
    keys = {"current_episode", "current_frame", "goal_episode", "goal_frame", "T_gt_xyyaw", "T_gt", "match_id"}
    assert set(one) >= keys
    assert one["T_gt"].shape == (4, 4) and one["current_episode"] in index.episodes


def test_stored_and_in_memory_chains_agree(world):
    ds = world["ds"]
    fresh = compute_chain(ds, ChainOptions())
    assert fresh.anchors.equals(ds.derived_table("chain_anchors"))
    assert fresh.matches.equals(ds.derived_table("chain_matches"))
    assert isinstance(fresh.index, ChainIndex) and len(fresh.index) == world["summary"].pairs_available
    pooled = compute_chain(ds, ChainOptions(), executor=LocalExecutor(2))  # anchors on two spawned workers
    assert pooled.anchors.equals(fresh.anchors) and pooled.matches.equals(fresh.matches)
    other = ChainIndex.from_dataset(ds, nm=10)  # different options: computed in memory
    assert other.nm == 10 and other.cur_frames.shape[1] == 11 and len(other) > 0


def test_offsets_are_sampled_by_time(world):
    ds = world["ds"]
    index = ChainIndex.from_dataset(ds)
    f = ds.frames("episode_000", "spherical")
    t_of = dict(zip(f["frame_index"].to_pylist(), f["t_ns"].to_pylist()))
    rows = np.flatnonzero(index.anchor_episode_idx == index.episodes.index("episode_000"))
    for r in rows:
        anchor_t = t_of[int(index.cur_frames[r, 0])]
        for k in range(index.nm + 1):
            for frames, sign in ((index.cur_frames, -1), (index.goal_frames, 1)):
                if frames[r, k] >= 0:
                    assert abs(t_of[int(frames[r, k])] - (anchor_t + sign * k * 1e9 / 3.0)) <= 0.5e9 / 3.0


def test_inconsistent_detection_is_an_outlier(world):
    ds = world["ds"]
    ar = ds.table("ar_detections", "episode_000")
    odom = ds.table("odometry", "episode_000")
    frames = ds.frames("episode_000", "spherical")
    opts = ChainOptions()
    clean = episode_anchors("episode_000", ar, odom, frames, opts)
    tag = clean["tag_id"][0]
    rows = np.flatnonzero(ar["tag_id"].to_numpy() == tag)
    bad = rows[len(rows) // 2]
    bx = ar["bx"].to_numpy().copy()
    bx[bad] += 1.5
    shifted = ar.set_column(ar.column_names.index("bx"), "bx", pa.array(bx))
    got = episode_anchors("episode_000", shifted, odom, frames, opts)
    assert got["n_inliers"][0] == clean["n_inliers"][0] - 1

    def odom_tag(a):
        pose = np.array([a["odom_x"][0], a["odom_y"][0], a["odom_yaw"][0]])
        return se2_to_se3(pose) @ np.asarray(a["T_base_tag"][0]).reshape(4, 4)

    assert np.allclose(odom_tag(got)[:3, 3], odom_tag(clean)[:3, 3], atol=0.02)
    single = episode_anchors("episode_000", shifted, odom, frames, replace(opts, average=False))
    assert single["n_inliers"][0] == got["n_inliers"][0]


def test_plot_chain_writes_a_png(world, tmp_path):
    out = plot_chain(world["ds"], 0, tmp_path / "chain.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(UsageError, match="no chain id"):
        plot_chain(world["ds"], 10**6, tmp_path / "x.png")


def test_bad_options_and_camera_are_usage_errors(world):
    with pytest.raises(OptionError, match="rate: must be > 0") as err:
        ChainOptions(rate=0)
    assert err.value.option == "rate" and isinstance(err.value, UsageError)
    for field, value in (("nm", -1), ("max_range_m", 0.1), ("min_detections", 0), ("materialize", -1)):
        with pytest.raises(OptionError) as err:
            ChainOptions(**{field: value})
        assert err.value.option == field and field in str(err.value)
    with pytest.raises(UsageError, match="no camera 'nope'"):
        compute_chain(world["ds"], ChainOptions(camera="nope"))
    result = CliRunner().invoke(cli, ["chain", str(world["ds"].root), "--camera", "nope"])
    assert result.exit_code != 0


def test_a_chain_killed_between_its_tables_is_refused_not_mixed(world, tmp_path):
    """A chain re-run with other options killed after its first table (HURON_DATA_FAULT kills it at that commit):
    the new chain_anchors beside the old matches and pairs is never served; a rerun finishes it."""
    import os
    import shutil
    import subprocess
    import sys

    from huron_data.errors import DatasetError
    from huron_data.format.io import FAULT_ENV

    root = tmp_path / "ds"
    shutil.copytree(world["ds"].root, root)
    log = tmp_path / "commits.log"
    code = (
        "from huron_data.processors.chain import ChainOptions, run_chain; "
        f"run_chain({str(root)!r}, ChainOptions(laps=True, max_range_m=3.0), progress=False)"
    )
    env = {**os.environ, FAULT_ENV: f"log:{log}"}
    probe = tmp_path / "probe"
    shutil.copytree(world["ds"].root, probe)
    subprocess.run([sys.executable, "-c", code.replace(str(root), str(probe))], env=env, check=True)
    commits = log.read_text().splitlines()
    # the first commit after chain_anchors.parquet is renamed into place: the outputs.json that lists it
    k = next(i for i, line in enumerate(commits, 1) if line.endswith("chain_anchors.parquet")) + 1
    killed = subprocess.run([sys.executable, "-c", code], env={**os.environ, FAULT_ENV: f"rename:{k}"})
    assert killed.returncode == -9
    ds = Dataset(root)
    assert "chains" not in ds.manifest.derived
    for name in ("chain_anchors", "chain_matches", "chain_pairs"):
        with pytest.raises(DatasetError, match="part of an unfinished result.*re-run `huron-data chain`"):
            ds.derived_table(name)
    run_chain(root, ChainOptions(laps=True, max_range_m=3.0), progress=False).raise_for_failures()
    assert Dataset(root).derived_table("chain_anchors").num_rows > 0
