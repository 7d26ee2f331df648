"""Geometry of the synthetic sensors: figures land where the camera models say, LiDAR matches the plan."""

from __future__ import annotations

import numpy as np
import pytest

from huron_data.cameras.models import DualFisheye
from huron_data.geometry import se3_inverse
from huron_data.readers.profile import load_profile
from huron_data.sim.render import (
    BODY_BGR,
    DualFisheyeCamera,
    Figure,
    FisheyeCamera,
    LaserScanner,
    PanoramaRenderer,
    figure_parts,
)
from huron_data.sim.synth import (
    SensorConfig,
    T_world_fisheye_optical,
    extrinsics,
    spherical_camera,
    spherical_geometry,
    visible_tags,
)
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
    # the equidistant model itself: r = f * theta about the axis at (319.5, 239.5) with pixel centres at
    # integers, (320, 240) in the camera models' convention, as the huron profile declares the fisheye
    p = np.array([np.sin(0.5), 0.0, np.cos(0.5)])
    u, v = fe.project(p)
    assert u - 319.5 == pytest.approx(155.0 * 0.5) and v == pytest.approx(239.5)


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


# ----------------------------------------------------------------- the spherical camera as a THETA dual fisheye

Z_THETA = 0.35  # base_link -> theta_link
SHIRT = (0.1, 0.1, 0.9)  # B, G, R: a red shirt, nowhere else in the world


@pytest.fixture(scope="module")
def theta(world):
    """The synthetic spherical camera as synth renders it by default (1280 x 640 dual fisheye)."""
    cam = spherical_camera(world, SensorConfig())
    assert isinstance(cam, DualFisheyeCamera)
    return cam


def test_default_spherical_camera_is_the_profiles_dual_fisheye(theta):
    s = SensorConfig()
    assert (s.spherical_model, s.spherical_width, s.spherical_height) == ("dual_fisheye", 1280, 640)
    assert (s.spherical_pano_width, s.spherical_pano_height) == (1280, 640)
    model = load_profile("huron").cameras["spherical"].geometry(1280, 640)
    assert isinstance(model, DualFisheye) and theta.model == model == spherical_geometry(s)
    # the pixels that see the scene are the model's mask: two circles minus the robot's body in the back lens
    assert np.array_equal(theta.valid, model.valid_mask())
    assert theta.occluded.sum() > 10_000
    rows, cols = np.nonzero(theta.occluded)
    assert cols.min() >= 640 and rows.min() >= 0.68 * 640  # bottom of the back lens (the right half)


def _redness(px):
    b, g, r = (float(c) for c in px)
    return r - max(b, g)


def _chest_rays(fx, fy):
    """Rays (theta_link, REP-103) from the camera at ROBOT to points on the figure's axis at chest height."""
    return [np.array([fx - ROBOT[0], fy - ROBOT[1], z - Z_THETA]) for z in (1.05, 1.15, 1.25)]


@pytest.mark.parametrize(
    "bearing_deg,dist,lenses",
    [
        (0.0, 3.0, {"front"}),  # straight ahead: centre of the front lens (left half)
        (20.0, 3.0, {"front"}),
        (180.0, 1.6, {"back"}),  # straight behind: centre of the back lens (right half)
        (-140.0, 1.8, {"back"}),
        (90.0, 2.5, {"front", "back"}),  # across the seam: both 190 degree lenses see the person
        (-90.0, 1.2, {"front", "back"}),
    ],
)
def test_pedestrian_colour_where_the_dual_fisheye_model_projects_them(world, theta, bearing_deg, dist, lenses):
    b = np.radians(bearing_deg)
    fx, fy = ROBOT[0] + dist * np.cos(b), ROBOT[1] + dist * np.sin(b)
    fig = Figure(fx, fy, np.pi, 0.0, 1.75, SHIRT, (0.2, 0.2, 0.2), (0.5, 0.6, 0.8), (0.05, 0.05, 0.05))
    empty = theta.render(ROBOT[0], ROBOT[1], Z_THETA, ROBOT[2])
    shown = theta.render(ROBOT[0], ROBOT[1], Z_THETA, ROBOT[2], [fig])
    diff = np.any(empty != shown, axis=2)
    assert diff.sum() > 300
    assert not diff[~theta.valid].any()  # nothing is drawn outside the circles or over the robot's body
    model = theta.model
    seen_by = set()
    for ray in _chest_rays(fx, fy):
        # the lens the model picks (nearest its axis): one pixel, one bearing, red as the shirt
        u, v, ok, lens = model.project_with_lens(ray)
        assert ok
        assert model.lenses[int(lens)].name in lenses
        assert _redness(shown[int(v), int(u)]) > 100, (bearing_deg, u, v, shown[int(v), int(u)])
        assert (u < 640) == (model.lenses[int(lens)].name == "front")
        # every lens that sees the point shows the shirt there (both near the seam)
        for i, ln in enumerate(model.lenses):
            ui, vi, si = model.project_lens(ray, i)
            if si and theta.valid[int(vi), int(ui)]:
                seen_by.add(ln.name)
                assert _redness(shown[int(vi), int(ui)]) > 100, (ln.name, ui, vi, shown[int(vi), int(ui)])
    assert seen_by == lenses
    # the bearing recovered from the pixel (the model's ray) is the person's bearing
    u, v, _ok = model.project(_chest_rays(fx, fy)[1])
    ray, _valid = model.rays(u, v)
    assert np.degrees(abs((np.arctan2(ray[1], ray[0]) - b + np.pi) % (2 * np.pi) - np.pi)) < 0.2


def test_dual_fisheye_black_outside_the_lenses_and_the_robot_body_in_its_polygon(world, theta):
    gain = (0.9, 1.05, 1.2)
    # a person right behind the robot, close enough for their feet to reach down towards the body
    figs = [Figure(0.55, 1.5, 0.0, 0.0, 1.75, SHIRT, (0.2, 0.2, 0.2), (0.5, 0.6, 0.8), (0.05, 0.05, 0.05))]
    img = theta.render(ROBOT[0], ROBOT[1], Z_THETA, ROBOT[2], figs, [(0.9, 1.6, 0.15)], gain)
    assert img.shape == (640, 1280, 3)
    assert not img[~theta.inside].any()  # black outside both circles
    assert np.array_equal(img[theta.occluded], theta.background(gain)[theta.occluded])
    body = img[theta.occluded].astype(float)
    top, bottom = np.asarray(BODY_BGR[0]) * gain, np.asarray(BODY_BGR[1]) * gain
    assert np.all(body <= np.ceil(np.maximum(top, bottom)) + 0.5) and np.all(body >= np.floor(np.minimum(top, bottom)))
    assert body.max() < 70 and (body.max(axis=1) - body.min(axis=1)).max() < 20  # dark grey plastic
    # the scene next to the body (floor) is far brighter, and the body is not black
    seen_back = theta.valid & (np.arange(1280)[None, :] >= 640)
    assert img[seen_back].mean() > 2 * body.mean() and body.mean() > 15


def test_dual_fisheye_lens_centres_and_horizon(world, theta):
    """The lens axes look along +x (front, left half) and -x (back, right half) of theta_link, image up = +z."""
    model = theta.model
    zenith_v = 320 * (1 - 90 / 95)  # equidistant, 190 degrees across the circle
    for ray, (u0, v0) in (([1.0, 0, 0], (320, 320)), ([-1.0, 0, 0], (960, 320)), ([0, 0, 1.0], (320, zenith_v))):
        u, v, ok = model.project(np.asarray(ray))
        assert ok and abs(u - u0) < 1e-6 and abs(v - v0) < 1e-6
    # the back lens is not mirrored: the robot's left (+y) is on the right of the back lens, the left of the front
    u, _v, _ = model.project(np.array([-1.0, 1.0, 0.0]))
    assert u > 960
    u, _v, _ = model.project(np.array([1.0, 1.0, 0.0]))
    assert u < 320
    # in the rendered image the ceiling (light panels) is at the top of each circle, the floor at the bottom
    img = theta.render(ROBOT[0], ROBOT[1], Z_THETA, ROBOT[2]).astype(float).mean(axis=2)
    rows = np.arange(640)[:, None]
    for uc in (320, 960):
        lens = theta.valid & (np.abs(np.arange(1280) - uc) < 320)[None, :]
        assert img[lens & (rows < 120)].mean() > img[lens & (rows > 520)].mean() + 10


def test_dual_fisheye_remaps_the_panorama_and_sizes_are_configurable(world):
    small = SensorConfig(spherical_width=960, spherical_height=480)
    assert (small.spherical_pano_width, small.spherical_pano_height) == (960, 480)
    cam = spherical_camera(world, small)
    assert (cam.width, cam.height) == (960, 480)
    x, y, yaw = 22.0, -2.0, 2.3
    pano = cam.pano.render(x, y, Z_THETA, yaw)
    img = cam.render(x, y, Z_THETA, yaw)
    # a scene pixel is the panorama sampled (bilinear) along the pixel's ray; pixel centres at i + 0.5
    rng = np.random.default_rng(0)
    vs, us = np.nonzero(cam.valid)
    pick = rng.choice(len(us), 300, replace=False)
    ray, _ = cam.model.rays(us[pick] + 0.5, vs[pick] + 0.5)
    phi = np.arctan2(ray[:, 1], ray[:, 0])
    el = np.arcsin(ray[:, 2])
    pu = np.rint((480 - phi * 960 / (2 * np.pi)) % 960).astype(int) % 960
    pv = np.clip(np.rint(240 - el * 480 / np.pi), 0, 479).astype(int)
    near = np.abs(img[vs[pick], us[pick]].astype(int) - pano[pv, pu].astype(int)).max(axis=1)
    assert np.median(near) <= 2  # the nearest panorama pixel: equal but at edges
    equi = SensorConfig(spherical_model="equirectangular")
    assert (equi.spherical_width, equi.spherical_height) == (960, 480)
    pr = spherical_camera(world, equi)
    assert isinstance(pr, PanoramaRenderer) and (pr.width, pr.height) == (960, 480)
    assert np.array_equal(pr.render(x, y, Z_THETA, yaw), PanoramaRenderer(world, 960, 480).render(x, y, Z_THETA, yaw))


@pytest.mark.parametrize("facing_deg", [0.0, 90.0, 180.0])  # tag ahead (front lens), at the seam, behind (back lens)
def test_tag_cells_where_the_dual_fisheye_model_projects_them(world, theta, facing_deg):
    tag = world.tags[1]
    n = tag.T_world_tag[:2, 2]  # out of the wall, towards the route
    cx, cy = tag.position[:2] + 1.0 * n
    yaw = np.arctan2(-n[1], -n[0]) - np.radians(facing_deg)  # the tag at bearing facing_deg
    img = theta.render(cx, cy, Z_THETA, yaw)
    c, s = np.cos(yaw), np.sin(yaw)
    R_wc = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    pat = tag.pattern()
    n = pat.shape[0]  # the family's cells across, border included (8 for apriltag_36h11)
    half, cell = tag.size / 2, tag.size / n
    checked = 0
    for i in range(n):
        for j in range(n):
            p = tag.T_world_tag @ np.array([-half + (j + 0.5) * cell, half - (i + 0.5) * cell, 0.0, 1.0])
            ray = R_wc.T @ (p[:3] - np.array([cx, cy, Z_THETA]))
            u, v, ok = theta.model.project(ray)
            assert ok
            grey = img[int(v), int(u)].astype(float).mean()
            assert (grey > 200) if pat[i, j] else (grey < 40), (i, j, pat[i, j], grey)
            checked += 1
    assert checked == n * n
