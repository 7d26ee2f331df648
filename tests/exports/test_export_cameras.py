"""What the GNM and LeRobot exports write for a dual-fisheye spherical camera (issue 19, item 6).

The recording's spherical stream is a RICOH THETA-style dual-fisheye frame drawn through the huron profile's lens
model from a panorama with three marks: red straight ahead, green to the left (+90 deg), blue straight behind.
The exports are read back and the marks looked for where each kind of image must show them.
"""

from __future__ import annotations

import json
import pickle

import cv2
import numpy as np
import pytest

from huron_data.cameras.models import model_from_params
from huron_data.cameras.reproject import from_equirectangular
from huron_data.convert import convert
from huron_data.errors import UsageError
from huron_data.exports.gnm import GnmExportOptions, run_export_gnm
from huron_data.exports.lerobot import LeRobotExportOptions, run_export_lerobot
from huron_data.format.reader import Dataset
from huron_data.readers.profile import load_profile
from tests.bagfactory import BagSpec, write_ros1_bag

RED, GREEN, BLUE = (0, 0, 255), (0, 255, 0), (255, 0, 0)  # BGR


def marked_panorama(width: int = 1280) -> np.ndarray:
    h = width // 2
    pano = np.full((h, width, 3), 128, np.uint8)
    pano[h // 2 :, :] = 90  # the floor darker than the walls
    for u, colour in ((width // 2, RED), (width // 4, GREEN), (0, BLUE), (width, BLUE)):
        cv2.circle(pano, (u, h // 2), h // 12, colour, -1)
    return pano


def dual_fisheye_frame(width: int = 640) -> np.ndarray:
    params = load_profile("huron").cameras["spherical"].params()
    model = model_from_params(params, width, width // 2)
    return from_equirectangular(marked_panorama(), model)


def colour_share(img_bgr: np.ndarray, colour: tuple[int, int, int]) -> float:
    """Share of pixels within 60 of ``colour`` in every channel."""
    return float((np.abs(img_bgr.astype(int) - np.array(colour)).max(axis=-1) < 60).mean())


def centre(img_bgr: np.ndarray) -> np.ndarray:
    h, w = img_bgr.shape[:2]
    return img_bgr[h // 2 - 2 : h // 2 + 3, w // 2 - 2 : w // 2 + 3].reshape(-1, 3).mean(axis=0)


@pytest.fixture(scope="module")
def theta(tmp_path_factory):
    """Two 6 s episodes (forward at 0.4 m/s) whose spherical frames are the marked dual-fisheye frame (640x320),
    with 256x128 training copies; the huron profile's camera models."""
    base = tmp_path_factory.mktemp("theta_exports")
    frame = dual_fisheye_frame()
    bags = [write_ros1_bag(base / f"run{i}.bag", BagSpec(duration_s=6, spherical_images=(frame,))) for i in range(2)]
    root = base / "ds"
    assert convert(bags, root, image_sizes={"spherical": (256, 128)}, progress=False).ok
    ds = Dataset(root)
    assert ds.episode_meta(ds.episode_ids[0]).cameras["spherical"].model == "dual_fisheye"  # the huron profile
    return root


def gnm(root, out, **fields):
    return run_export_gnm(root, GnmExportOptions(out=out, camera="spherical", min_length=5, **fields), progress=False)


def _images(out):
    segs = sorted(p for p in out.iterdir() if p.is_dir() and (p / "traj_data.pkl").is_file())
    assert segs
    return [cv2.imread(str(p)) for seg in segs for p in sorted(seg.glob("*.jpg"))], segs


def test_gnm_writes_a_forward_perspective_view_of_a_dual_fisheye_camera_by_default(theta, tmp_path):
    out = tmp_path / "front"
    report = gnm(theta, out)
    assert report.view == "front" and report.image_size == (160, 120)
    images, segs = _images(out)
    assert all(img.shape == (120, 160, 3) for img in images)
    img = images[0]
    # straight ahead is the image centre; 120 degrees wide: neither the left mark (90 deg) nor the one behind
    assert np.abs(centre(img) - RED).max() < 60, centre(img)
    assert colour_share(img, BLUE) == 0.0 and colour_share(img, GREEN) == 0.0
    assert colour_share(img, RED) > 0.02
    # upright and level: the floor (darker) below the horizon, the walls above
    assert img[100:, :, :].mean() < img[:20, :, :].mean()
    marker = json.loads((out / "huron_export.json").read_text())
    assert marker["options"]["view"] == "front" and marker["options"]["hfov_deg"] == 120.0
    images_info = marker["images"]
    assert images_info["camera_models"] == ["dual_fisheye"] and images_info["view"] == "front"
    f = 80.0 / np.tan(np.radians(60.0))
    assert images_info["pinhole"] == pytest.approx({"fx": f, "fy": f, "cx": 80.0, "cy": 60.0, "hfov_deg": 120.0})
    assert all(v["kind"] == "front" and v["yaw_deg"] == pytest.approx(0.0) for v in images_info["per_episode"].values())
    assert "--view front --hfov 120" in marker["command"]
    assert "perspective view looking forward" in (out / "README.md").read_text()
    with open(segs[0] / "traj_data.pkl", "rb") as fh:
        assert len(pickle.load(fh)["yaw"]) == len(list(segs[0].glob("*.jpg")))


def test_gnm_front_lens_is_the_forward_lens_circle(theta, tmp_path):
    report = gnm(theta, tmp_path / "lens", view="front_lens")
    assert report.view == "front_lens" and report.image_size == (128, 128)
    images, _ = _images(tmp_path / "lens")
    img = images[0]
    assert img.shape == (128, 128, 3)
    assert np.abs(centre(img) - RED).max() < 60
    assert colour_share(img, GREEN) > 0.001  # the left mark near the lens edge (90 of 95 degrees)
    assert colour_share(img, BLUE) == 0.0
    assert img[:4, :4].max() < 40  # outside the circle: black


def test_gnm_raw_is_the_stored_frame_and_warns_about_their_centre_crop(theta, tmp_path):
    out = tmp_path / "raw"
    report = gnm(theta, out, view="raw")
    assert report.image_size == (256, 128) and report.copied_images == report.frames  # the training copies
    assert any("centre crop to 4:3 cuts across both lenses" in w for w in report.warnings)
    images, _ = _images(out)
    ds = Dataset(theta)
    stored = ds.image(ds.episode_ids[0], "spherical", 0, size="small", decode=True)[:, :, ::-1]
    assert np.abs(images[0].astype(int) - stored.astype(int)).mean() < 3
    # the raw frame: both lenses, the back lens's blue mark in the right half
    assert colour_share(images[0][:, 128:], BLUE) > 0.001 and colour_share(images[0][:, :128], BLUE) == 0.0


def test_gnm_fisheye_stays_raw_and_views_need_a_360_camera(theta, tmp_path):
    report = run_export_gnm(theta, GnmExportOptions(out=tmp_path / "fish", min_length=5), progress=False)
    assert report.camera == "fisheye" and report.view == "raw" and report.image_size == (160, 120)
    with pytest.raises(UsageError, match=r"view 'front' needs a dual_fisheye or equirectangular camera"):
        run_export_gnm(theta, GnmExportOptions(out=tmp_path / "no", view="front", min_length=5), progress=False)
    assert not (tmp_path / "no").exists()


def test_gnm_cli_view_and_hfov(theta, tmp_path):
    from click.testing import CliRunner

    from cli.main import cli

    out = tmp_path / "cli"
    args = ["export", str(theta), "-o", str(out), "--camera", "spherical", "--min-length", "5", "--hfov", "90", "-q"]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    assert "spherical front 160x120" in result.output
    assert json.loads((out / "huron_export.json").read_text())["options"]["hfov_deg"] == 90.0
    bad = CliRunner().invoke(cli, [*args[:-3], "--hfov", "200"])
    assert bad.exit_code == 2 and "--hfov" in bad.output


def test_lerobot_writes_the_raw_dual_fisheye_frame_and_states_its_model(theta, tmp_path):
    import av

    out = tmp_path / "lerobot"
    report = run_export_lerobot(theta, LeRobotExportOptions(out=out, cameras=("spherical",)), progress=False)
    assert report.ok
    ds = Dataset(theta)
    ep = ds.episode_ids[0]
    cam = ds.episode_meta(ep).cameras["spherical"]
    info = json.loads((out / "meta" / "info.json").read_text())
    feature = info["features"]["observation.images.spherical"]
    w, h = cam.small_size
    assert feature["shape"] == [h, w, 3]  # the training-size copy of the raw frame: 2:1, both lenses
    meta = feature["info"]
    assert meta["video.width"] == w and meta["video.height"] == h
    assert meta["camera.model"] == "dual_fisheye" and meta["camera.frame_id"] == cam.frame_id
    assert meta["camera.lenses"] == cam.lenses and meta["camera.occlusions"] == (cam.occlusions or [])
    assert meta["camera.recorded_size"] == [cam.width, cam.height]
    rebuilt = model_from_params(
        {"model": meta["camera.model"], "width": w, "height": h, "lenses": meta["camera.lenses"]}
    )
    assert rebuilt.name == "dual_fisheye"
    card = (out / "README.md").read_text()
    assert "raw dual-fisheye frame as recorded" in card and "not a panorama" in card
    video = next((out / "videos" / "observation.images.spherical").rglob("*.mp4"))
    with av.open(str(video)) as container:
        first = next(container.decode(video=0)).to_ndarray(format="rgb24")
    stored = ds.image(ep, "spherical", 0, size="small", decode=True)
    assert first.shape == stored.shape
    assert np.abs(first.astype(int) - stored.astype(int)).mean() < 6  # one H.264 round trip apart


def test_lerobot_loader_reads_a_dual_fisheye_export(theta, tmp_path):
    """LeRobot's own LeRobotDataset (peers venv) takes the camera.* keys in the feature's info and gives the raw
    dual-fisheye frame."""
    from tests.peers.run import run_peer
    from tests.readers.test_lerobot import psnr

    out = tmp_path / "lerobot"
    run_export_lerobot(theta, LeRobotExportOptions(out=out, cameras=("spherical",)), progress=False)
    got = run_peer("read_lerobot.py", str(out), "--items", "0", tmp_path=tmp_path)
    assert got["camera_keys"] == ["observation.images.spherical"]
    ds = Dataset(theta)
    image = np.array(got["items"][0]["observation.images.spherical"], dtype=np.uint8)
    assert psnr(image, ds.image(ds.episode_ids[0], "spherical", 0, size="small", decode=True)) > 30


def test_a_front_view_of_an_equirectangular_panorama_and_of_a_turned_camera():
    """``render`` through any 360 model: the panorama's centre column is straight ahead; a view turned by yaw
    looks where it says (90 deg: the left mark)."""
    from huron_data.cameras.models import Equirectangular
    from huron_data.exports.gnm.view import ImageView, render

    pano = marked_panorama()
    model = Equirectangular(pano.shape[1], pano.shape[0])
    ahead = render(pano, model, ImageView("front"), (160, 120))
    assert ahead.shape == (120, 160, 3) and np.abs(centre(ahead) - RED).max() < 60
    left = render(pano, model, ImageView("front", yaw=np.pi / 2), (160, 120))
    assert np.abs(centre(left) - GREEN).max() < 60 and colour_share(left, RED) == 0.0
    dual = load_profile("huron").cameras["spherical"].geometry(640, 320)
    behind = render(dual_fisheye_frame(), dual, ImageView("front", yaw=np.pi), (160, 120))
    assert np.abs(centre(behind) - BLUE).max() < 60
