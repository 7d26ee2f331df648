"""Geometry of the synthetic sensors: figures land where the camera models say, LiDAR matches the plan."""

from __future__ import annotations

import numpy as np
import pytest

from huron_data.geometry import se3_inverse
from huron_data.sim.render import Figure, FisheyeCamera, LaserScanner, PanoramaRenderer, figure_parts
from huron_data.sim.synth import T_world_fisheye_optical, extrinsics, visible_tags
from huron_data.sim.world import default_world

ROBOT = (1.5, 1.5, 0.0)  # south-west corner of the loop, heading east along the south corridor


def _figure(x, y, heading=np.pi):
    return Figure(
        x=x,
        y=y,
        heading=heading,
        phase=0.0,
        height=1.75,
        shirt=(0.1, 0.1, 0.9),
        trousers=(0.2, 0.2, 0.2),
        skin=(0.5, 0.6, 0.8),
        hair=(0.05, 0.05, 0.05),
        speed=0.0,
    )


@pytest.fixture(scope="module")
def world():
    return default_world()


@pytest.mark.parametrize("bearing_deg,dist", [(0.0, 3.0), (20.0, 3.0), (-30.0, 2.0), (180.0, 1.2)])
def test_pedestrian_column_in_equirectangular(world, bearing_deg, dist):
    W, H = 960, 480
    cam = PanoramaRenderer(world, W, H)
    b = np.radians(bearing_deg)
    fx, fy = ROBOT[0] + dist * np.cos(b), ROBOT[1] + dist * np.sin(b)
    empty = cam.render(ROBOT[0], ROBOT[1], 0.35, ROBOT[2])
    shown = cam.render(ROBOT[0], ROBOT[1], 0.35, ROBOT[2], [_figure(fx, fy)])
    cols = np.nonzero(np.any(empty != shown, axis=(0, 2)))[0]
    assert len(cols) > 10
    if cols.max() - cols.min() > W / 2:  # the figure straddles the seam behind the robot
        cols = np.where(cols < W / 2, cols + W, cols)
    centre = 0.5 * (cols.min() + cols.max())
    expected = (W / 2 - b * W / (2 * np.pi)) % W
    assert abs(((centre - expected + W / 2) % W) - W / 2) <= 2.0
    rows = np.nonzero(np.any(empty != shown, axis=(1, 2)))[0]
    top = -np.inf  # highest elevation of the head and hair spheres (tangent rays)
    for kind, px, py, r, zc, _z1, _c in figure_parts(_figure(fx, fy)):
        if kind == "sph":
            dc, dz = np.hypot(px - ROBOT[0], py - ROBOT[1]), zc - 0.35
            top = max(top, np.arctan2(dz, dc) + np.arcsin(r / np.hypot(dc, dz)))
    assert abs(rows.min() - (H / 2 - top * H / np.pi)) <= 1.5


def test_pedestrian_pixel_in_fisheye(world):
    fe = FisheyeCamera(world)
    b = np.radians(-30.0)
    fx, fy = ROBOT[0] + 2.5 * np.cos(b), ROBOT[1] + 2.5 * np.sin(b)
    T_wc = T_world_fisheye_optical(ROBOT)
    cx, cy = ROBOT[0] + 0.10, ROBOT[1]
    empty = fe.render(cx, cy, 0.30, ROBOT[2])
    shown = fe.render(cx, cy, 0.30, ROBOT[2], [_figure(fx, fy)])
    diff = np.any(empty != shown, axis=2)
    assert diff.sum() > 200
    T_cw = se3_inverse(T_wc)
    checked = 0
    for z in np.linspace(0.3, 1.3, 6):  # points on the body axis: legs to chest
        p = T_cw @ np.array([fx, fy, z, 1.0])
        u, v = fe.project(p[:3])
        row = int(round(v))
        xs = np.nonzero(diff[row])[0]
        assert len(xs) > 0
        assert abs(0.5 * (xs.min() + xs.max()) - u) <= 2.0
        checked += 1
    assert checked == 6
    # the equidistant model itself: r = f * theta
    p = np.array([np.sin(0.5), 0.0, np.cos(0.5)])
    u, v = fe.project(p)
    assert u - 320.0 == pytest.approx(155.0 * 0.5) and v == pytest.approx(240.0)


def test_lidar_ranges_match_floor_plan(world):
    lidar = LaserScanner(world)
    x, y = 6.0, 1.2  # south corridor: outer wall y = 0, inner wall y = 3
    true = lidar.true_ranges(x, y, 0.0)
    i_right = int(round((-np.pi / 2 - lidar.angle_min) / lidar.angle_increment))
    i_left = int(round((np.pi / 2 - lidar.angle_min) / lidar.angle_increment))
    i_back = 0  # angle_min = -pi: west, the outer wall x = 0
    assert true[i_right] == pytest.approx(1.2, abs=1e-9)
    assert true[i_left] == pytest.approx(1.8, abs=1e-9)
    assert true[i_back] == pytest.approx(6.0, abs=1e-9)
    # every beam hitting a corridor wall between x = 3 and x = 14 agrees with the plane distance
    a = lidar.angles
    down = (np.sin(a) < -0.2) & np.isfinite(true)
    hit_x = x + true[down] * np.cos(a[down])
    sel = (hit_x > 0.5) & (hit_x < 13.5)
    assert np.allclose(true[down][sel], y / -np.sin(a[down][sel]), atol=1e-9)
    noisy = lidar.scan(x, y, 0.0, rng=np.random.default_rng(3))
    finite = np.isfinite(noisy) & (true < lidar.range_max - 0.05)
    err = noisy[finite] - true[finite]
    assert np.all(np.abs(err) <= 4 * lidar.noise_sigma)
    assert 0.7 * lidar.noise_sigma < err.std() < 1.3 * lidar.noise_sigma
    assert np.all(np.isposinf(noisy[true > lidar.range_max + 0.1]))
    legs = np.array([[x + 2.0, y, 0.06]])
    assert lidar.true_ranges(x, y, 0.0, legs)[360] == pytest.approx(1.94, abs=1e-9)


def test_tags_visible_only_in_front_and_in_range(world):
    tag = world.tags[0]
    n = tag.T_world_tag[:3, 2]
    p = tag.position
    facing = (p[0] + 2.0 * n[0] - 0.10, p[1] + 2.0 * n[1], np.arctan2(-n[1], -n[0]))
    ids = [t.tag_id for t, *_ in visible_tags(world, facing)]
    assert tag.tag_id in ids
    away = (facing[0], facing[1], facing[2] + np.pi)
    assert tag.tag_id not in [t.tag_id for t, *_ in visible_tags(world, away)]
    far = (p[0] + 5.0 * n[0], p[1] + 5.0 * n[1], facing[2])
    assert tag.tag_id not in [t.tag_id for t, *_ in visible_tags(world, far)]
    ext = extrinsics()
    assert np.allclose(ext["T_base_link_fisheye_optical"][:3, 2], [1, 0, 0])
    assert np.allclose(ext["T_base_link_fisheye_optical"][:3, 0], [0, -1, 0])


@pytest.mark.parametrize("seed", [0, 1])
def test_fan_ray_casting_matches_brute_force(world, seed):
    from huron_data.sim.world import cast_fan, cast_rays

    rng = np.random.default_rng(seed)
    for i in range(60):
        o = rng.uniform([-1.0, -9.0], [45.0, 25.0])
        yaw = rng.uniform(-4.0, 4.0)
        if i % 3 == 0:  # LiDAR beams
            ang = yaw - np.pi + np.arange(720) * 2 * np.pi / 720
        elif i % 3 == 1:  # full panorama, columns to the right
            ang = yaw + (480 - np.arange(960)) * 2 * np.pi / 960
        else:  # the fisheye's column window
            ang = yaw + (480 - np.arange(250, 711)) * 2 * np.pi / 960
        d = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        for a, b in zip(cast_rays(o, d, world.walls), cast_fan(o, ang, world.walls)):
            assert np.array_equal(a, b, equal_nan=True)
    # not an even fan: falls back to the brute force
    ang = np.array([0.0, 0.3, 1.7])
    d = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    for a, b in zip(cast_rays((6.0, 1.2), d, world.walls), cast_fan((6.0, 1.2), ang, world.walls)):
        assert np.array_equal(a, b, equal_nan=True)


def _reference_floor_ceiling(cam, x, y, z, yaw, gain):
    """The floor and ceiling evaluated per pixel from their definitions (0.5 m tiles with 2.5 cm
    grout, 0.75 x 0.6 m light panels on a 3 x 1.5 m grid, shading by distance), with a wall mask."""
    H = cam.height
    ang = yaw + cam.phi
    cu, su = np.cos(ang), np.sin(ang)
    g = np.asarray(gain) * 255.0
    tan = cam.tan_e.astype(np.float64)[:, None]
    vf, vc = cam.v_floor0, cam.v_ceil1
    out = np.zeros((H, len(ang), 3))
    rf = z / -tan[vf:]
    gx, gy = 2 * (x + rf * cu), 2 * (y + rf * su)
    checker = (np.floor(gx) + np.floor(gy)).astype(int) & 1
    grout = (gx - np.floor(gx) < 0.05) | (gy - np.floor(gy) < 0.05)
    level = np.where(grout, 0.32, 0.50 + 0.12 * checker) / (1.0 + 0.06 * rf)
    out[vf:] = level[..., None] * np.array([0.80, 0.86, 0.92]) * g
    rc = (cam.world.wall_height - z) / tan[:vc]
    fx, fy = (x + rc * cu) / 3.0, (y + rc * su) / 1.5
    lamp = (fx - np.floor(fx) < 0.25) & (fy - np.floor(fy) < 0.4)
    out[:vc] = np.where(lamp, 1.0, 0.75 / (1.0 + 0.05 * rc))[..., None] * np.array([0.92, 0.93, 0.90]) * g
    from huron_data.sim.world import cast_rays

    dist, _, _ = cast_rays((x, y), np.stack([cu, su], axis=1), cam.world.walls)
    zh = z + tan * dist[None, :]
    plane = (zh < 0.0) | (zh > cam.world.wall_height)
    plane[vc:vf] = False  # the horizon row is wall
    return np.clip(np.rint(out), 0, 255), plane


@pytest.mark.parametrize("pose", [(1.5, 1.5, 0.0), (22.0, -2.0, 2.3), (42.3, 12.0, -1.6)])
def test_floor_and_ceiling_textures_match_their_definition(world, pose):
    cam = PanoramaRenderer(world, 960, 480)
    gain = (0.9, 1.1, 1.3)
    x, y, yaw = pose
    img = cam.render(x, y, 0.35, yaw, gain=gain).astype(float)
    ref, plane = _reference_floor_ceiling(cam, x, y, 0.35, yaw, gain)
    diff = np.abs(img - ref).max(axis=2)[plane]
    assert plane.sum() > 100_000
    assert diff.mean() < 0.5  # shading rounding
    assert np.mean(diff > 3) < 0.003  # pattern edges within a fraction of a millimetre


def test_fisheye_bands_equal_one_remap(world):
    import cv2

    fe = FisheyeCamera(world)
    args = (ROBOT[0] + 0.10, ROBOT[1], 0.30, ROBOT[2], [_figure(3.5, 0.8)], [(3.0, 1.6, 0.12)], (1.0, 0.95, 1.1))
    window = fe.pano.render(*args)
    full = cv2.remap(
        window,
        fe.map_x,
        fe.map_y,
        interpolation=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=(0, 0, 0),
    )
    assert np.array_equal(fe.render(*args), full)
    assert not fe.render(*args)[~fe.valid].any()
