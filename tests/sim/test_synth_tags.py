"""The synthetic world's fiducial tags are real ones: ``cv2.aruco`` finds them in the rendered camera images,
with sub-pixel corners where the camera models project the truth; the family is an option and is recorded."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from huron_data.cameras.models import Equidistant
from huron_data.geometry import se2_to_se3, se3_inverse
from huron_data.processors.tags.detect import TagDetector
from huron_data.processors.tags.families import TagFamilyError, marker_cells
from huron_data.sim.render import FisheyeCamera, PanoramaRenderer
from huron_data.sim.synth import (
    SensorConfig,
    SynthOptions,
    T_world_fisheye_optical,
    camera_models,
    extrinsics,
    load_truth,
    spherical_camera,
    spherical_geometry,
    synthesize_episode,
    visible_tags,
)
from huron_data.sim.world import DEFAULT_TAG_FAMILY, TAG_QUIET_ZONE_CELLS, default_world
from huron_data.stage import OptionError

CORNER_TOL_PX = 0.5
GAIN = (0.85, 1.0, 1.1)  # an episode's lighting gain (B, G, R)
# (tag id, fisheye distance in front of the tag [m], offset to the tag's right [m], turn from facing it [deg])
POSES = [(1, 1.2, 0.0, 0.0), (4, 1.1, 0.15, 8.0), (9, 1.0, -0.1, -12.0), (6, 1.25, 0.05, 4.0)]


def _detect(family: str, img) -> dict[int, np.ndarray]:
    """id -> corners [4, 2] (OpenCV's pixel convention: pixel centres at integers) as the tags stage finds
    them (huron_data.processors.tags: OpenCV's aruco detector, a second decoding pass, edge-fitted corners)."""
    grey = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    return {d.tag_id: d.corners - 0.5 for d in TagDetector(family).detect(grey)}


@pytest.fixture(scope="module")
def world():
    return default_world()


@pytest.fixture(scope="module")
def fisheye(world):
    s = SensorConfig()
    return FisheyeCamera(
        world, s.fisheye_width, s.fisheye_height, s.fisheye_f, s.fisheye_cx, s.fisheye_cy, s.fisheye_fov_deg
    )


def _tag(world, tag_id):
    (tag,) = [t for t in world.tags if t.tag_id == tag_id]
    return tag


def _facing(tag, dist, right=0.0, turn_deg=0.0):
    """Robot pose (x, y, yaw) whose fisheye (0.10 m ahead of base_link) is ``dist`` m in front of the tag's
    plane and ``right`` m to its right, heading towards the wall turned ``turn_deg`` to the left."""
    n = tag.T_world_tag[:2, 2]  # out of the wall
    x_axis = tag.T_world_tag[:2, 0]  # to the right seen from the front
    yaw = float(np.arctan2(-n[1], -n[0]) + np.radians(turn_deg))
    cam = tag.position[:2] + dist * n + right * x_axis
    ahead = float(extrinsics()["T_base_link_fisheye_link"][0, 3])
    base = cam - ahead * np.array([np.cos(yaw), np.sin(yaw)])
    return float(base[0]), float(base[1]), yaw


def _render_fisheye(fisheye, pose, gain=(1.0, 1.0, 1.0)):
    """The fisheye image of robot pose ``pose``, as synth renders it."""
    x, y, yaw = pose
    t = extrinsics()["T_base_link_fisheye_link"][:3, 3]
    c, s = np.cos(yaw), np.sin(yaw)
    return fisheye.render(x + t[0] * c, y + t[0] * s, t[2], yaw, gain=gain)


def _in_camera(T_world_cam, points_world):
    T = se3_inverse(T_world_cam)
    return points_world @ T[:3, :3].T + T[:3, 3]


def _fisheye_truth(pose, tag):
    """The tag's corners projected through the fisheye's equidistant model, OpenCV's pixel convention."""
    p = _in_camera(T_world_fisheye_optical(pose), tag.corners())
    decl = camera_models()["fisheye"]  # r = f theta about (cx, cy), integer pixel centres (OpenCV's convention)
    # the same model in huron_data.cameras (pixel i spans [i, i + 1)): the centre half a pixel further on
    model = Equidistant(
        decl["width"], decl["height"], decl["f"], decl["f"], decl["cx"] + 0.5, decl["cy"] + 0.5, fov_deg=170.0
    )
    u, v, ok = model.project(p)
    assert ok.all()
    return np.stack([u, v], axis=1) - 0.5


def _spherical_truth(pose, tag, model):
    T_world_theta = se2_to_se3(np.asarray(pose)) @ extrinsics()["T_base_link_theta_link"]
    u, v, ok = model.project(_in_camera(T_world_theta, tag.corners()))
    assert ok.all()
    return np.stack([u, v], axis=1) - 0.5  # the model's pixel centres are at i + 0.5


def _corner_errors(found, truth):
    return np.linalg.norm(found - truth, axis=1)


# --------------------------------------------------------------------------------------------------- the fisheye


@pytest.mark.parametrize("tag_id, dist, right, turn_deg", POSES)
def test_fisheye_tag_detected_at_its_truth_corners(world, fisheye, tag_id, dist, right, turn_deg):
    tag = _tag(world, tag_id)
    pose = _facing(tag, dist, right, turn_deg)
    seen = {t.tag_id: d for t, _T, d, _view in visible_tags(world, pose)}
    assert set(seen) == {tag_id} and 1.0 <= seen[tag_id] <= 1.5  # the detector of the published stream sees it
    img = _render_fisheye(fisheye, pose, GAIN)
    found = _detect(DEFAULT_TAG_FAMILY, img)
    assert list(found) == [tag_id]  # its own id, nothing else
    truth = _fisheye_truth(pose, tag)
    assert np.allclose(truth, fisheye.project(_in_camera(T_world_fisheye_optical(pose), tag.corners())))
    err = _corner_errors(found[tag_id], truth)
    print(f"fisheye tag {tag_id} at {seen[tag_id]:.2f} m: corner errors {np.round(err, 3).tolist()} px")
    assert err.max() < CORNER_TOL_PX, err


def test_fisheye_tag_edges_are_anti_aliased_and_have_a_quiet_zone(world, fisheye):
    tag = _tag(world, 1)
    pose = _facing(tag, 1.2)
    img = _render_fisheye(fisheye, pose).astype(np.float64).mean(axis=2)
    truth = _fisheye_truth(pose, tag)
    # along the row through the middle of the left and right edges, the grey level crosses half way between
    # paper and black where the model puts the edge (not at a whole pixel)
    h = tag.size / 2.0
    mid = np.array([[-h, 0.0, 0.0, 1.0], [h, 0.0, 0.0, 1.0]]) @ tag.T_world_tag.T
    uv = fisheye.project(_in_camera(T_world_fisheye_optical(pose), mid[:, :3]))
    black, paper = 0.03 * 255, 0.97 * 255
    for (u, v), step in zip(uv, (1, -1)):
        row = img[int(round(v))]
        i = int(np.floor(u)) - 3 * step
        line = row[i : i + 7 * step : step]  # from the paper into the black square
        k = int(np.argmax(line < (black + paper) / 2))
        assert 0 < k and line[k - 1] > (black + paper) / 2
        crossing = i + step * (k - 1 + (line[k - 1] - (black + paper) / 2) / (line[k - 1] - line[k]))
        assert abs(crossing - u) < 0.2, (crossing, u)
        assert np.any((line > black + 20) & (line < paper - 20))  # an edge pixel in between: anti-aliased
    # the quiet zone: paper (one cell of the pattern wide) all around the black square
    cell_px = (truth[1, 0] - truth[0, 0]) / tag.pattern().shape[0]
    assert tag.quiet_zone == pytest.approx(TAG_QUIET_ZONE_CELLS * tag.size / tag.pattern().shape[0])
    (x0, y0), (x1, y1) = truth[0], truth[2]
    q = TAG_QUIET_ZONE_CELLS * cell_px
    ring = [img[int(y0 - q / 2), int(x0) : int(x1)], img[int(y1 + q / 2) + 1, int(x0) : int(x1)]]
    ring += [img[int(y0) : int(y1), int(x0 - q / 2)], img[int(y0) : int(y1), int(x1 + q / 2) + 1]]
    for strip in ring:
        assert strip.min() > 0.9 * paper, strip


def test_tags_paint_only_their_own_pixels(world, fisheye):
    """Rendering without a tag differs only inside its printed square (the rest of the image is unchanged)."""
    tag = _tag(world, 4)
    x, y, yaw = _facing(tag, 1.1, 0.1, 6.0)
    bare = dataclasses.replace(world, tags=tuple(t for t in world.tags if t.tag_id != tag.tag_id))
    with_tags = PanoramaRenderer(world, 960, 480).render(x, y, 0.35, yaw, gain=GAIN)
    without = PanoramaRenderer(bare, 960, 480).render(x, y, 0.35, yaw, gain=GAIN)
    diff = np.any(with_tags != without, axis=2)
    assert diff.sum() > 500
    # every changed pixel lies within the printed square (quiet zone included) seen from the camera
    reach = tag.size / 2.0 + tag.quiet_zone
    pts = np.array([[sx * reach, sy * reach, 0.0, 1.0] for sx in (-1, 1) for sy in (-1, 1)]) @ tag.T_world_tag.T
    rel = pts[:, :3] - np.array([x, y, 0.35])
    phi = (np.arctan2(rel[:, 1], rel[:, 0]) - yaw + np.pi) % (2 * np.pi) - np.pi
    u = 480 - phi * 960 / (2 * np.pi)
    v = 240 - np.arctan2(rel[:, 2], np.hypot(rel[:, 0], rel[:, 1])) * 480 / np.pi
    rows, cols = np.nonzero(diff)
    assert cols.min() >= np.floor(u.min()) - 1 and cols.max() <= np.ceil(u.max()) + 1
    assert rows.min() >= np.floor(v.min()) - 1 and rows.max() <= np.ceil(v.max()) + 1


# ---------------------------------------------------------------------------------------- the dual fisheye (THETA)


@pytest.fixture(scope="module")
def theta(world):
    return spherical_camera(world, SensorConfig())


@pytest.mark.parametrize("tag_id, dist, right, turn_deg", [*POSES, (2, 1.2, 0.0, 60.0), (7, 1.2, 0.1, 150.0)])
def test_dual_fisheye_tag_detected_at_its_truth_corners(world, theta, tag_id, dist, right, turn_deg):
    tag = _tag(world, tag_id)
    pose = _facing(tag, dist, right, turn_deg)  # turned 60 / 150 deg: near the front lens' edge, in the back lens
    img = theta.render(pose[0], pose[1], float(extrinsics()["T_base_link_theta_link"][2, 3]), pose[2], gain=GAIN)
    found = _detect(DEFAULT_TAG_FAMILY, img)
    assert list(found) == [tag_id]
    model = spherical_geometry(SensorConfig())
    assert model == theta.model
    err = _corner_errors(found[tag_id], _spherical_truth(pose, tag, model))
    print(f"dual fisheye tag {tag_id} turned {turn_deg:g} deg: corner errors {np.round(err, 3).tolist()} px")
    # near a lens' rim the fisheye bends a 20 px tag's sides measurably; the corners fit straight lines to them
    tolerance = CORNER_TOL_PX + (0.1 if abs(turn_deg) >= 45 else 0.0)
    assert err.max() < tolerance, err


# ------------------------------------------------------------------------------------------------ other families


def test_another_family_renders_its_own_ids():
    family = "aruco_5x5_1000"
    world = default_world(family)
    assert world is default_world("ARUCO_5X5_1000") and world.tag_family == family
    assert [t.tag_id for t in world.tags] == list(range(12))
    s = SensorConfig(tag_family=family)
    fisheye = FisheyeCamera(
        world, s.fisheye_width, s.fisheye_height, s.fisheye_f, s.fisheye_cx, s.fisheye_cy, s.fisheye_fov_deg
    )
    theta = spherical_camera(world, s)
    z_theta = float(extrinsics()["T_base_link_theta_link"][2, 3])
    worst = []
    for tag in world.tags:
        assert tag.family == family and np.array_equal(tag.pattern(), marker_cells(family, tag.tag_id))
        assert tag.pattern().shape == (7, 7)
        pose = _facing(tag, 1.15, 0.05, 5.0)
        img = _render_fisheye(fisheye, pose)
        found = _detect(family, img)
        assert list(found) == [tag.tag_id]
        assert _detect(DEFAULT_TAG_FAMILY, img) == {}  # not a tag of the default family
        worst.append(_corner_errors(found[tag.tag_id], _fisheye_truth(pose, tag)).max())
        found = _detect(family, theta.render(pose[0], pose[1], z_theta, pose[2]))
        assert list(found) == [tag.tag_id]
        worst.append(_corner_errors(found[tag.tag_id], _spherical_truth(pose, tag, theta.model)).max())
    print(f"{family}: worst corner error {max(worst):.3f} px over 12 tags, both cameras")
    assert max(worst) < CORNER_TOL_PX
    # the default family's world is another one, with other patterns
    assert default_world().tag_family == DEFAULT_TAG_FAMILY
    assert default_world().tags[0].pattern().shape == (8, 8)


def test_synth_records_the_family(tmp_path):
    family = "aruco_5x5_1000"
    synthesize_episode(tmp_path, 0, 0.05, seed=1, sensors=SensorConfig(tag_family=family))
    truth = load_truth(tmp_path / "episode_000.truth")
    assert truth["tags"].column("family").to_pylist() == [family] * 12
    doc = truth["truth"]
    assert doc["tags"]["family"] == family and doc["tags"]["dictionary"] == "cv2.aruco.DICT_5X5_1000"
    assert doc["tags"]["ids"] == list(range(12)) and doc["tags"]["cells"] == 7
    assert doc["tags"]["quiet_zone_m"] == pytest.approx(0.2 / 7)
    assert doc["parameters"]["sensors"]["tag_family"] == family


# ------------------------------------------------------------------------------------------------------- errors


def test_bad_family_is_one_error_naming_the_option(tmp_path, capsys):
    from cli.main import main

    for make in (SynthOptions, SensorConfig):
        with pytest.raises(OptionError) as info:
            make(tag_family="apriltag_99h1")
        assert info.value.option == "tag_family"
        message = str(info.value)
        assert "\n" not in message and "apriltag_99h1" in message and "apriltag_36h11" in message
    assert SynthOptions(tag_family="tag36h11").tag_family == "apriltag_36h11"  # canonical names
    assert SensorConfig(tag_family="Aruco_5x5_1000").tag_family == "aruco_5x5_1000"
    assert SynthOptions().tag_family == DEFAULT_TAG_FAMILY == "apriltag_36h11"
    with pytest.raises(TagFamilyError):
        default_world("apriltag_99h1")
    with pytest.raises(SystemExit) as exit_info:
        main(["synth", "-o", str(tmp_path / "x"), "--tag-family", "apriltag_99h1", "--no-progress"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--tag-family" in err and "apriltag_99h1" in err and "Traceback" not in err, err
    assert not (tmp_path / "x").exists()
