"""Camera models: the THETA S dual fisheye against the authors' released mask and frames, reprojection, errors."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from huron_data.cameras.calibrate import fit_dual_fisheye, mask_iou
from huron_data.cameras.models import (
    CameraModelError,
    DualFisheye,
    Equidistant,
    Equirectangular,
    Lens,
    Pinhole,
    model_from_params,
)
from huron_data.cameras.reproject import PerspectiveView, from_equirectangular, reproject, to_equirectangular
from huron_data.errors import ProfileError
from huron_data.format.meta import CameraMeta
from huron_data.readers.profile import load_profile

THETA = Path(__file__).resolve().parents[1] / "data" / "theta"
FRAMES = ["sample_cur.png"] + [f"sample_past{k}.png" for k in range(1, 7)] + ["sample_goal.png"]


def theta(width: int = 1280, height: int = 640) -> DualFisheye:
    m = load_profile("huron").cameras["spherical"].geometry(width, height)
    assert isinstance(m, DualFisheye)
    return m


def released_mask() -> np.ndarray:
    return np.loadtxt(THETA / "mask_360view.csv", delimiter=",").astype(bool)


def test_declared_mask_matches_the_released_one():
    mask = released_mask()
    assert mask.shape == (128, 256)
    ours = theta(256, 128).valid_mask()
    iou = float((ours & mask).sum() / (ours | mask).sum())
    assert iou >= 0.99
    assert mask_iou(theta(), mask) == pytest.approx(iou)
    # every pixel the released code keeps black is black in ours too (the robot body, outside the circles)
    assert not (ours & ~mask).any()


def test_lens_axes_and_the_seam():
    m = theta(1280, 640)
    u, v, ok, lens = m.project_with_lens(np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0], [0, 1.0, 0]]))
    assert ok.all()
    np.testing.assert_allclose(u[:2], [320.0, 960.0])  # front lens centre, back lens centre
    np.testing.assert_allclose(v[:2], [320.0, 320.0])
    assert v[2] < 40 and lens[2] == 0  # up: the top of a circle
    # the robot's right (-y) is the front lens' right rim and the back lens' left rim; the back lens is not mirrored
    assert u[3] > 600 and lens[3] == 0
    r = np.array([[math.cos(math.radians(a)), math.sin(math.radians(a)), 0.0] for a in (85.0, 95.0)])
    ul, _, okl, lensl = m.project_with_lens(r)  # the robot's left: front lens' left rim, back lens' right rim
    assert okl.all() and list(lensl) == [0, 1] and ul[0] < 40 and ul[1] > 1240
    # across the seam: 2 degrees either side of +90 degrees go to different lenses, both valid
    r = np.array([[math.cos(math.radians(a)), math.sin(math.radians(a)), 0.0] for a in (88.0, 92.0)])
    _, _, ok2, lens2 = m.project_with_lens(r)
    assert ok2.all() and list(lens2) == [0, 1]


def test_rays_and_pixels_round_trip_at_any_size():
    for w, h in ((256, 128), (1280, 640), (1920, 960)):
        m = theta(w, h)
        uu, vv = np.meshgrid(np.linspace(0, w, 97)[1:-1], np.linspace(0, h, 49)[1:-1])
        d, ok = m.rays(uu, vv)
        _, rho = m.lens_of(uu, vv)
        sel = ok & (rho < 0.94)  # where one lens is the best (inside both fov circles the nearer axis wins)
        pu, pv, seen = m.project(d[sel])
        assert seen.all()
        np.testing.assert_allclose(pu, uu[sel], atol=1e-6)
        np.testing.assert_allclose(pv, vv[sel], atol=1e-6)
        np.testing.assert_allclose(np.linalg.norm(d[sel], axis=-1), 1.0)
    # one declaration serves every size: the same ray lands at the same fraction of the image
    ray = np.array([[-0.8, 0.3, -0.2]])
    a, b = theta(256, 128).project(ray), theta(1920, 960).project(ray)
    assert a[0][0] / 256 == pytest.approx(b[0][0] / 1920) and a[1][0] / 128 == pytest.approx(b[1][0] / 960)


@pytest.mark.parametrize("projection", ["equidistant", "equisolid", "stereographic"])
def test_projections_reach_the_rim_at_half_the_fov(projection):
    lens = Lens("front", 0.5, 0.5, 0.5, 0.5, 200.0, projection)
    m = DualFisheye(400, 400, (lens,))
    t = math.radians(100.0)
    u, v, ok = m.project(np.array([[math.cos(t), -math.sin(t), 0.0], [math.cos(0.3), 0.0, math.sin(0.3)]]))
    assert ok.all() and u[0] == pytest.approx(400.0) and v[0] == pytest.approx(200.0)
    d, _ = m.rays(u[1:], v[1:])
    np.testing.assert_allclose(d[0], [math.cos(0.3), 0.0, math.sin(0.3)], atol=1e-9)


def test_the_robot_body_hides_the_bottom_of_the_back_lens():
    m = theta(1280, 640)
    down_back = np.array([[-math.cos(math.radians(40)), 0.0, -math.sin(math.radians(40))]])
    down_front = np.array([[math.cos(math.radians(40)), 0.0, -math.sin(math.radians(40))]])
    assert not m.project(down_back)[2][0]  # the back lens sees the robot, not the floor there
    assert m.project(down_front)[2][0]


def test_equirectangular_round_trip_of_the_real_frame():
    img = cv2.resize(cv2.imread(str(THETA / "sample_cur.png")), (1280, 640), interpolation=cv2.INTER_CUBIC)
    m = theta()
    pano = to_equirectangular(img, m)
    assert pano.shape == (640, 1280, 3)
    back = from_equirectangular(to_equirectangular(img, m, 2560, 1280), m)
    valid = m.valid_mask()
    inner = valid & (m.lens_of(*np.meshgrid(np.arange(1280) + 0.5, np.arange(640) + 0.5))[1] < 0.9)
    diff = np.abs(back.astype(int) - img.astype(int))[inner]
    assert diff.mean() < 4.0
    assert (back[~valid] == 0).all()
    # the panorama's column W/2 looks forward: the front lens centre, W/4 looks left
    np.testing.assert_allclose(pano[320, 640].astype(int), img[320, 320].astype(int), atol=25)


def test_perspective_view_rays_and_projection():
    v = PerspectiveView.looking_at(math.radians(120), math.radians(-10), 70.0, 300, 200)
    u, w = np.meshgrid(np.linspace(1, 299, 7), np.linspace(1, 199, 5))
    d, ok = v.rays(u, w)
    pu, pv, seen = v.project(d)
    assert ok.all() and seen.all()
    np.testing.assert_allclose(pu, u, atol=1e-9)
    np.testing.assert_allclose(pv, w, atol=1e-9)
    c, _ = v.rays(np.array([150.0]), np.array([100.0]))
    assert math.degrees(math.atan2(c[0, 1], c[0, 0])) == pytest.approx(120.0)
    assert math.degrees(math.asin(c[0, 2])) == pytest.approx(-10.0)
    assert math.degrees(v.hfov) == pytest.approx(70.0)
    # a view of the real frame behind the robot is upright: the floor (dark bottom rows) below the ceiling
    img = cv2.resize(cv2.imread(str(THETA / "sample_cur.png")), (1280, 640), interpolation=cv2.INTER_CUBIC)
    view = reproject(img, theta(), PerspectiveView.looking_at(math.pi, 0.0, 80.0, 300, 300))
    assert view.shape == (300, 300, 3) and view[:100].mean() > 10


def test_other_models():
    e = Equirectangular(960, 480)
    u, v, ok = e.project(np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))
    np.testing.assert_allclose(u, [480.0, 240.0])
    f = Equidistant(640, 480, 155.0, 155.0, 320.0, 240.0, 170.0)
    d, ok = f.rays(np.array([320.0]), np.array([240.0]))
    np.testing.assert_allclose(d[0], [0, 0, 1.0])
    assert f.resized(320, 240).fx == pytest.approx(77.5)
    p = Pinhole(640, 480, 500.0, 500.0, 320.0, 240.0)
    pu, pv, pok = p.project(np.array([[0.1, -0.1, 1.0]]))
    assert pok[0] and pu[0] == pytest.approx(370.0) and pv[0] == pytest.approx(190.0)


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"model": "dual_fisheye", "width": 640, "height": 320}, "needs `lenses`"),
        ({"model": "dual_fisheye", "width": 640, "height": 320, "lenses": [{"name": "a", "cx": 0.2}]}, "lacks cy"),
        (
            {
                "model": "dual_fisheye",
                "width": 64,
                "height": 32,
                "lenses": [{**dict.fromkeys("cx cy rx ry".split(), 0.3), "name": "a", "projection": "fisheye"}],
            },
            "projection 'fisheye'",
        ),
        (
            {
                "model": "dual_fisheye",
                "width": 64,
                "height": 32,
                "lenses": [{"name": "a", "cx": 0.2, "cy": 0.5, "rx": 0.2, "ry": 0.5, "lense": 1}],
            },
            "not known",
        ),
        ({"model": "equidistant", "width": 64, "height": 32}, "needs fx, cx, cy"),
        ({"model": "cylindrical", "width": 64, "height": 32}, "not one of"),
        ({"model": "equirectangular", "width": 0, "height": 32}, "positive"),
    ],
)
def test_bad_declarations_name_the_key(params, message):
    with pytest.raises(CameraModelError, match=message):
        model_from_params(params)


def test_profile_with_a_bad_lens_is_refused_with_its_key(tmp_path):
    doc = yaml.safe_load((Path(__file__).resolve().parents[2] / "schemas" / "profiles" / "huron.yaml").read_text())
    doc["cameras"]["spherical"]["lenses"][1]["projection"] = "fisheye"
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ProfileError, match=r"cameras\.spherical: lens 'back': projection 'fisheye'"):
        load_profile(path)


def test_camera_meta_keeps_the_lenses():
    cam = {**load_profile("huron").cameras["spherical"].params(), "topic": "/theta/image/compressed", "file": "x.mcap"}
    meta = CameraMeta.from_json(cam)
    assert meta.lenses is not None and len(meta.lenses) == 2 and meta.occlusions
    again = CameraMeta.from_json(meta.to_json())
    assert again == meta
    g = meta.geometry(256, 128)
    assert isinstance(g, DualFisheye) and (g.width, g.height) == (256, 128)


def test_fit_recovers_the_lens_circles_from_the_real_frames():
    frames = [cv2.imread(str(THETA / f)) for f in FRAMES]
    model, report = fit_dual_fisheye(frames)
    assert report["frames"] == 8 and report["occlusion"]
    for lens, cx in zip(model.lenses, (0.25, 0.75)):
        assert lens.cx == pytest.approx(cx, abs=0.003) and lens.cy == pytest.approx(0.5, abs=0.006)
        assert lens.rx == pytest.approx(0.25, abs=0.003) and lens.ry == pytest.approx(0.5, abs=0.006)
    assert mask_iou(model, released_mask()) >= 0.97
    with pytest.raises(ValueError, match="no frames"):
        fit_dual_fisheye([])
