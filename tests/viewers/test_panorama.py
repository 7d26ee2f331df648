"""The spherical camera in the viewers as it is recorded (dual fisheye: boxes in the raw image's pixels), and with
``--panorama`` as a 2:1 equirectangular panorama with the boxes mapped through the camera model.

Boxes are placed by hand (``placed_world`` in conftest.py) where the dataset's own camera model puts people at
known bearings: ahead, behind (the back lens's centre, the panorama's seam), at the side and behind-right; the
.rrd and the MCAP are read back and compared with the stored images, the model, and ``to_equirectangular``.
"""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from cli.main import cli
from huron_data.cameras.models import DualFisheye, Equirectangular, Lens
from huron_data.cameras.reproject import to_equirectangular
from huron_data.format.reader import Dataset
from huron_data.viewers.panorama import boxes_to_panorama, panorama_model, panorama_size, split_at_seam
from tests.viewers.conftest import PLACED

THETA = DualFisheye(
    1280,
    640,
    (
        Lens("front", 0.25, 0.5, 0.25, 0.5, 190.0),
        Lens("back", 0.75, 0.5, 0.25, 0.5, 190.0, yaw_deg=180.0),
    ),
)


def _ray(bearing_deg: float, elevation_deg: float = 0.0) -> np.ndarray:
    b, e = np.radians(bearing_deg), np.radians(elevation_deg)
    return np.array([np.cos(e) * np.cos(b), np.cos(e) * np.sin(b), np.sin(e)])


def _pixel_box(model, bearing_deg: float, half: float = 10.0) -> np.ndarray:
    u, v, ok = model.project(_ray(bearing_deg, -5.0))
    assert ok
    return np.array([[u - half, v - 2 * half, u + half, v + 2 * half]])


# --------------------------------------------------------------------------- the mapping, pure


def test_split_at_seam_cuts_boxes_that_run_past_either_end():
    pieces, src = split_at_seam(np.array([[-10, 1, 20, 5], [90, 1, 110, 5], [30, 1, 40, 5], [-5, 0, 200, 9]]), 100)
    assert src.tolist() == [0, 0, 1, 1, 2, 3]
    np.testing.assert_allclose(
        pieces, [[90, 1, 100, 5], [0, 1, 20, 5], [90, 1, 100, 5], [0, 1, 10, 5], [30, 1, 40, 5], [0, 0, 100, 9]]
    )


def test_a_box_ahead_maps_to_the_panorama_centre_and_one_behind_is_split_at_the_seam():
    pano = panorama_model(THETA)
    assert (pano.width, pano.height) == panorama_size(THETA) == (1280, 640)
    ahead, src = boxes_to_panorama(_pixel_box(THETA, 0.0), THETA)
    assert src.tolist() == [0]
    assert (ahead[0, 0] + ahead[0, 2]) / 2 == pytest.approx(pano.width / 2, abs=1.0)
    behind, src = boxes_to_panorama(_pixel_box(THETA, 180.0), THETA)
    assert src.tolist() == [0, 0]  # two pieces: one ends at the right edge, one starts at the left
    assert behind[0, 2] == pano.width and behind[1, 0] == 0.0
    assert behind[0, 0] > pano.width * 0.9 and behind[1, 2] < pano.width * 0.1
    np.testing.assert_allclose(behind[0, [1, 3]], behind[1, [1, 3]])  # the same rows


def test_mapped_boxes_hold_the_rays_of_their_pixels():
    """Every pixel of a box, through the model, falls in the mapped box (or one of its pieces)."""
    pano = panorama_model(THETA)
    for bearing in (0.0, 45.0, 89.0, 91.0, 135.0, 180.0, -100.0):
        box = _pixel_box(THETA, bearing, half=25.0)
        pieces, _ = boxes_to_panorama(box, THETA)
        u, v = np.meshgrid(np.linspace(box[0, 0], box[0, 2], 40), np.linspace(box[0, 1], box[0, 3], 40))
        d, _ = THETA.rays(u, v)
        seen = np.linalg.norm(d, axis=-1) > 0.5
        pu, pv, _ = pano.project(d[seen])
        inside = np.zeros(len(pu), bool)
        for u0, v0, u1, v1 in pieces:
            tol = 0.05  # px of a 1280 px panorama: the edges between the samples bulge a little
            inside |= (pu >= u0 - tol) & (pu <= u1 + tol) & (pv >= v0 - tol) & (pv <= v1 + tol)
        assert inside.all(), bearing
        # and the box is tight: its centre's bearing is the one it was placed at
        c = THETA.rays((box[0, 0] + box[0, 2]) / 2, (box[0, 1] + box[0, 3]) / 2)[0]
        cu, _, _ = pano.project(c)
        assert any(u0 <= cu <= u1 for u0, _, u1, _ in pieces), bearing


def test_boxes_outside_the_lens_circles_are_dropped():
    pieces, src = boxes_to_panorama(np.array([[630.0, 0.0, 650.0, 8.0]]), THETA)  # between the circles, at the top
    assert len(pieces) == len(src) == 0


# --------------------------------------------------------------------------- Rerun


def run_cli(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(cli, [*args], catch_exceptions=False)
    return result.exit_code, result.output  # stdout and stderr


def _rrd_rows(path, entity: str, component: str):
    from tests.viewers.test_view_rerun import load, rows

    _, store = load(path)
    return rows(store, entity, component)


def _decode(blob: bytes) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(blob, np.uint8), cv2.IMREAD_COLOR)
    assert img is not None
    return img


def _stored_boxes(ds: Dataset, ep: str) -> dict[int, np.ndarray]:
    det = ds.table("detections", ep).to_pylist()
    out: dict[int, list] = {}
    for r in det:
        out.setdefault(int(r["frame_index"]), []).append([r["box_u0"], r["box_v0"], r["box_u1"], r["box_v1"]])
    return {k: np.asarray(v) for k, v in out.items()}


@pytest.fixture(scope="module")
def dual(placed_world):
    return placed_world("dual_fisheye")


@pytest.fixture(scope="module")
def rrd_panorama(dual, tmp_path_factory):
    pytest.importorskip("rerun", reason="the viewer tests need the [view] extra")
    out = tmp_path_factory.mktemp("pano") / "pano.rrd"
    code, output = run_cli(
        "view", str(dual["dataset"]), "--episode", dual["episode"], "--panorama", "-o", str(out), "-q"
    )
    assert code == 0, output
    assert "no panorama" not in output
    return out


def test_rerun_shows_the_raw_dual_fisheye_image_with_the_stored_boxes(dual, rrd_panorama):
    ds, ep = Dataset(dual["dataset"]), dual["episode"]
    cam = ds.episode_meta(ep).cameras["spherical"]
    assert cam.model == "dual_fisheye"
    frames = ds.frames(ep, "spherical")
    got = _rrd_rows(rrd_panorama, "/cameras/spherical", "EncodedImage:blob")
    assert got.num_rows == frames.num_rows
    blob = got["value"][0].values.flatten().to_numpy().tobytes()
    assert blob == ds.image(ep, "spherical", int(frames["frame_index"][0].as_py()))  # the stored bytes
    assert _decode(blob).shape[:2] == (cam.height, cam.width)
    centers = _rrd_rows(rrd_panorama, "/cameras/spherical/detections", "Boxes2D:centers")
    halves = _rrd_rows(rrd_panorama, "/cameras/spherical/detections", "Boxes2D:half_sizes")
    stored = _stored_boxes(ds, ep)
    by_time = dict(zip(frames["t_ns"].to_pylist(), frames["frame_index"].to_pylist()))
    for k in (0, centers.num_rows // 2):
        c = np.asarray(centers["value"][k].as_py())
        h = np.asarray(halves["value"][k].as_py())
        want = stored[by_time[centers["t_ns"][k].as_py()]]
        # exactly the stored boxes, one per person, none wrapped or cut: pixels of the two-lens image
        np.testing.assert_allclose(np.c_[c - h, c + h], want, atol=1e-3)


def test_rerun_panorama_is_the_reprojected_frame_with_boxes_where_the_model_maps_them(dual, rrd_panorama):
    ds, ep = Dataset(dual["dataset"]), dual["episode"]
    cam = ds.episode_meta(ep).cameras["spherical"]
    model = cam.geometry()
    frames = ds.frames(ep, "spherical")
    got = _rrd_rows(rrd_panorama, "/panoramas/spherical", "EncodedImage:blob")
    assert got.num_rows == frames.num_rows
    k = frames.num_rows // 2
    i = int(np.flatnonzero(got["t_ns"].to_numpy() == frames["t_ns"][k].as_py())[0])
    pano = _decode(got["value"][i].values.flatten().to_numpy().tobytes())
    assert pano.shape[:2] == (cam.height, 2 * cam.height)  # 2:1, the source's angular resolution
    source = _decode(ds.image(ep, "spherical", int(frames["frame_index"][k].as_py())))
    want = to_equirectangular(source, model)
    assert np.abs(pano.astype(float) - want.astype(float)).mean() < 4.0  # one JPEG round trip apart
    # the boxes: per person the model's bearing; the one straight behind is split at the seam
    W = 2 * cam.height
    centers = _rrd_rows(rrd_panorama, "/panoramas/spherical/detections", "Boxes2D:centers")
    halves = _rrd_rows(rrd_panorama, "/panoramas/spherical/detections", "Boxes2D:half_sizes")
    labels = _rrd_rows(rrd_panorama, "/panoramas/spherical/detections", "Boxes2D:labels")
    assert centers.num_rows == frames.num_rows
    c, h = np.asarray(centers["value"][i].as_py()), np.asarray(halves["value"][i].as_py())
    boxes = np.c_[c - h, c + h]
    names = labels["value"][i].as_py()
    eq = Equirectangular(W, cam.height)
    for tid, bearing in PLACED:
        mine = boxes[[n == str(tid) for n in names]]
        u_true, v_true, _ = eq.project(_ray(bearing, -5.0))
        assert any(u0 - 1 <= u_true <= u1 + 1 and v0 <= v_true <= v1 for u0, v0, u1, v1 in mine), (tid, mine)
        if bearing == 180.0:
            assert len(mine) == 2 and mine[:, 2].max() == pytest.approx(W) and mine[:, 0].min() == 0.0
        else:
            assert len(mine) == 1
            # 12 degrees wide in the world, give or take the box's bounding in the fisheye image
            assert 8.0 <= (mine[0, 2] - mine[0, 0]) * 360.0 / W <= 30.0, (tid, mine)
    pieces, _ = boxes_to_panorama(_stored_boxes(ds, ep)[int(frames["frame_index"][k].as_py())], model)
    np.testing.assert_allclose(np.sort(boxes, axis=0), np.sort(pieces, axis=0), atol=1e-3)


def test_rerun_blueprint_names_the_panorama_view(rrd_panorama):
    from rerun.chunk import RrdReader

    reader = RrdReader(rrd_panorama)
    (bp,) = reader.blueprints()
    t = reader.stream(store=bp).collect().reader(index="blueprint").to_arrow_table()
    origins = {
        str(v)
        for c in t.column_names
        if c.endswith("ViewBlueprint:space_origin")
        for v in t[c].to_pylist()
        if v is not None
    }
    assert any("panoramas/spherical" in o for o in origins), origins
    assert any("cameras/spherical" in o for o in origins), origins


# --------------------------------------------------------------------------- Foxglove


@pytest.fixture(scope="module")
def mcap_panorama(dual, tmp_path_factory):
    pytest.importorskip("foxglove", reason="the foxglove tests need the [foxglove] extra")
    pytest.importorskip("mcap_protobuf", reason="the foxglove tests need the [foxglove] extra")
    out = tmp_path_factory.mktemp("fox_pano") / "export"
    code, output = run_cli(
        "export", str(dual["dataset"]), "--format", "foxglove", "--panorama", "-o", str(out), "--end", "10", "-q"
    )
    assert code == 0, output
    return out


def test_foxglove_writes_the_raw_image_its_boxes_and_the_panorama(dual, mcap_panorama):
    from tests.viewers.test_export_foxglove import read_topics, validate_mcap

    ds, ep = Dataset(dual["dataset"]), dual["episode"]
    cam = ds.episode_meta(ep).cameras["spherical"]
    model = cam.geometry()
    path = mcap_panorama / f"{ep}.mcap"
    counts = validate_mcap(path)
    n = counts["/camera/spherical/image"]
    assert n > 0
    assert counts["/camera/spherical/boxes"] == counts["/camera/spherical/panorama/image"] == n
    assert counts["/camera/spherical/panorama/boxes"] == n
    assert "/camera/fisheye/panorama/image" not in counts  # only dual-fisheye cameras get one
    topics = read_topics(path)
    frames = ds.frames(ep, "spherical")
    by_time = dict(zip(frames["t_ns"].to_pylist(), frames["frame_index"].to_pylist()))
    stored = _stored_boxes(ds, ep)
    t, image = topics["/camera/spherical/image"][n // 2]
    assert image.data == ds.image(ep, "spherical", by_time[t])
    (_, raw_boxes) = [x for x in topics["/camera/spherical/boxes"] if x[0] == t][0]
    got = np.array([[p.points[0].x, p.points[0].y, p.points[2].x, p.points[2].y] for p in raw_boxes.points])
    np.testing.assert_allclose(np.sort(got, axis=0), np.sort(stored[by_time[t]], axis=0), atol=1e-3)
    (_, pano) = [x for x in topics["/camera/spherical/panorama/image"] if x[0] == t][0]
    img = _decode(pano.data)
    assert img.shape[:2] == (cam.height, 2 * cam.height) and pano.frame_id == cam.frame_id
    (_, pano_boxes) = [x for x in topics["/camera/spherical/panorama/boxes"] if x[0] == t][0]
    got = np.array([[p.points[0].x, p.points[0].y, p.points[2].x, p.points[2].y] for p in pano_boxes.points])
    want, src = boxes_to_panorama(stored[by_time[t]], model)
    np.testing.assert_allclose(np.sort(got, axis=0), np.sort(want, axis=0), atol=1e-3)
    assert len(got) == len(PLACED) + 1  # the person behind is two pieces
    assert sorted(tx.text for tx in pano_boxes.texts) == sorted(
        [str(tid) for tid, _ in PLACED] + [str(tid) for tid, b in PLACED if b == 180.0]
    )
    layout = json.dumps(json.loads((mcap_panorama / "layout.json").read_text()))
    assert "/camera/spherical/panorama/image" in layout and "/camera/spherical/panorama/boxes" in layout
    marker = json.loads((mcap_panorama / "huron_export.json").read_text())
    assert marker["options"]["panorama"] is True and "--panorama" in marker["command"]


# --------------------------------------------------------------------------- equirectangular cameras


def test_an_equirectangular_camera_gets_no_panorama_and_its_boxes_are_cut_at_its_seam(placed_world, tmp_path):
    pytest.importorskip("rerun", reason="the viewer tests need the [view] extra")
    world = placed_world("equirectangular")
    ds, ep = Dataset(world["dataset"]), world["episode"]
    cam = ds.episode_meta(ep).cameras["spherical"]
    out = tmp_path / "eq.rrd"
    code, output = run_cli("view", str(world["dataset"]), "--episode", ep, "--panorama", "-o", str(out), "-q")
    assert code == 0, output
    assert f"episode {ep!r} has no dual-fisheye camera" in output
    assert _rrd_rows(out, "/panoramas/spherical", "EncodedImage:blob").num_rows == 0
    centers = _rrd_rows(out, "/cameras/spherical/detections", "Boxes2D:centers")
    halves = _rrd_rows(out, "/cameras/spherical/detections", "Boxes2D:half_sizes")
    c, h = np.asarray(centers["value"][0].as_py()), np.asarray(halves["value"][0].as_py())
    boxes = np.c_[c - h, c + h]
    assert len(boxes) == len(PLACED) + 1  # the box behind runs past the seam: two pieces, both in the image
    assert boxes[:, 0].min() >= -1e-3 and boxes[:, 2].max() <= cam.width + 1e-3
    stored = world["boxes"][2]
    assert stored[0] < 0 < stored[2]
    want, _ = split_at_seam(np.array([world["boxes"][tid] for tid, _ in PLACED]), cam.width)
    np.testing.assert_allclose(np.sort(boxes, axis=0), np.sort(want, axis=0), atol=1e-3)


def test_the_panorama_of_the_training_copies_is_made_at_their_size(dual):
    from huron_data.viewers.scene import EpisodeScene

    ds, ep = Dataset(dual["dataset"]), dual["episode"]
    cam = ds.episode_meta(ep).cameras["spherical"]
    scene = EpisodeScene(ds, ep, size="small", panorama=True)
    assert scene.panorama_cameras == ["spherical"]
    w, h = cam.small_size
    assert scene.panorama_wh("spherical") == (2 * h, h)
    idx = int(ds.frames(ep, "spherical")["frame_index"][0].as_py())
    assert _decode(scene.panorama_image("spherical", idx)).shape[:2] == (h, 2 * h)
    # the boxes scaled to the copy, then mapped: the same bearings as at full size, in the copy's panorama
    small = scene.panorama_boxes("spherical")[idx].xyxy
    full = EpisodeScene(ds, ep, panorama=True).panorama_boxes("spherical")[idx].xyxy
    np.testing.assert_allclose(np.sort(small, axis=0), np.sort(full * (h / cam.height), axis=0), atol=1.0)
