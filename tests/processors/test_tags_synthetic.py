"""From images alone: synth (real tags drawn on its walls) + convert + tags + chain, against the ground truth."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from huron_data.format.meta import ChainSummary
from huron_data.format.reader import Dataset
from huron_data.geometry import wrap_angle
from huron_data.processors.chain import ChainOptions, run_chain
from huron_data.processors.tags import TagsOptions, run_tags
from huron_data.processors.tags.table import episode_tag_detections
from tests.processors.test_chain_world import NO_TAGS_EPISODE, build_chain_world, true_T_gt


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    paths = build_chain_world(tmp_path_factory.getbasetemp() / "chain_world")
    root = tmp_path_factory.mktemp("tags_world") / "ds"
    shutil.copytree(paths["dataset"], root)  # the shared dataset stays without image-found tags
    report = run_tags(root, TagsOptions(camera="fisheye", tag_size=0.2, workers=2), progress=False)
    report.raise_for_failures()
    return {"root": root, "synth": paths["synth"], "report": report}


def _errors(world, detections):
    run_chain(world["root"], ChainOptions(materialize=20, seed=1, detections=detections), progress=False)
    ds = Dataset(world["root"])
    p = ds.derived_table("chain_pairs")
    est = np.stack([p[c].to_numpy() for c in ("x", "y", "yaw")], axis=-1)

    def truth_of(episodes):  # the episode without its tag topic is a copy of the first recording
        return ["episode_000" if e == NO_TAGS_EPISODE else e for e in episodes]

    true = true_T_gt(
        world["synth"],
        truth_of(p["current_episode_id"].to_pylist()),
        p["current_t_ns"].to_numpy(),
        truth_of(p["goal_episode_id"].to_pylist()),
        p["goal_t_ns"].to_numpy(),
    )
    pos = np.hypot(est[:, 0] - true[:, 0], est[:, 1] - true[:, 1])
    yaw = np.degrees(np.abs(wrap_angle(est[:, 2] - true[:, 2])))
    return pos, yaw, ds.manifest.derived["chains"].summary_as(ChainSummary)


def test_tags_are_found_in_every_episode_even_without_a_detection_topic(world):
    s = world["report"].summary
    assert s.episodes == 3 and s.detections >= 40 and not s.unsized
    assert s.detections == sum(e.detections for e in world["report"].episodes.values())
    ds = Dataset(world["root"])
    assert ds.table("ar_detections", NO_TAGS_EPISODE).num_rows == 0  # its topic was removed from the bag
    found = episode_tag_detections(ds, NO_TAGS_EPISODE)  # auto: the images'
    assert found.num_rows > 0 and set(found["source"].to_pylist()) == {"image:fisheye:apriltag_36h11"}
    t = ds.table("tag_detections")
    assert set(t["family"].to_pylist()) == {"apriltag_36h11"} and set(t["frame_id"].to_pylist()) == {"fisheye_optical"}
    assert float(np.median(t["reprojection_px"].to_numpy())) < 0.5


def test_chaining_from_image_found_tags_is_as_good_as_from_the_published_ones(world):
    pos_r, yaw_r, _ = _errors(world, "recorded")
    pos_i, yaw_i, summary = _errors(world, "image")
    assert summary.detections == "image" and len(pos_i) >= 50
    assert summary.episodes_without_tags == ()  # the episode without the topic chains from its images
    print(
        f"recorded: {np.median(pos_r):.3f} m {np.median(yaw_r):.2f} deg; "
        f"image: {np.median(pos_i):.3f} m {np.median(yaw_i):.2f} deg"
    )
    assert np.median(pos_i) <= 1.5 * np.median(pos_r) and np.median(yaw_i) <= 1.5 * np.median(yaw_r)
    assert np.percentile(pos_i, 90) <= 0.15 and np.percentile(yaw_i, 90) <= 3.0


def test_a_stored_chain_is_redone_when_the_image_found_tags_change(world):
    first = run_chain(world["root"], ChainOptions(detections="image"), progress=False)
    assert first.ok
    run_tags(world["root"], TagsOptions(camera="fisheye", tag_size=0.2, frame_step=2), progress=False)
    from huron_data.processors.chain.compute import stored_chain

    ds = Dataset(world["root"])
    assert stored_chain(ds, ChainOptions(detections="image")) is None  # made from other image-found tags
    assert stored_chain(ds, ChainOptions(detections="recorded")) is None  # other options anyway
