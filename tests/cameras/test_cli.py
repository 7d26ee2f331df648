"""The camera models on the command line: convert --camera-model, calibrate, and their errors."""

from __future__ import annotations

from pathlib import Path

import cv2
import pytest
import yaml

from cli.main import main
from huron_data.format.reader import Dataset
from tests.bagfactory import BagSpec, write_ros1_bag

THETA = Path(__file__).resolve().parents[1] / "data" / "theta"
FRAMES = ["sample_cur.png"] + [f"sample_past{k}.png" for k in range(1, 7)]


@pytest.fixture(scope="module")
def theta_bag(tmp_path_factory) -> Path:
    """The seven released frames, at the recorded 1280x640, as the spherical stream of a bag."""
    imgs = tuple(cv2.resize(cv2.imread(str(THETA / f)), (1280, 640), interpolation=cv2.INTER_CUBIC) for f in FRAMES)
    return write_ros1_bag(
        tmp_path_factory.mktemp("theta_cli") / "theta.bag", BagSpec(duration_s=5.0, spherical_images=imgs)
    )


def run(argv: list[str], capsys) -> tuple[int, str, str]:
    """``huron-data ARGV``: exit code, stdout, stderr."""
    try:
        main(argv)
        code = 0
    except SystemExit as e:
        code = int(e.code or 0)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_convert_keeps_the_dual_fisheye_and_calibrate_measures_it(theta_bag, tmp_path, capsys):
    out = tmp_path / "ds"
    code, _, err = run(["convert", str(theta_bag), "-o", str(out), "-q"], capsys)
    assert code == 0, err
    ds = Dataset(out)
    cam = ds.camera_model(ds.episode_ids[0], "spherical")
    assert cam.model == "dual_fisheye" and (cam.width, cam.height) == (1280, 640)  # the recorded size
    code, text, err = run(["calibrate", str(out), "--camera", "spherical", "--frames", "15"], capsys)
    assert code == 0, err
    assert "mask IoU with the dataset's model (dual_fisheye): 0.9" in text
    decl = yaml.safe_load(text)["cameras"]["spherical"]
    assert decl["model"] == "dual_fisheye" and decl["frame_id"] == "theta_link"
    front, back = decl["lenses"]
    assert front["cx"] == pytest.approx(0.25, abs=0.004) and back["cx"] == pytest.approx(0.75, abs=0.004)
    assert front["rx"] == pytest.approx(0.25, abs=0.004) and back["ry"] == pytest.approx(0.5, abs=0.012)
    assert decl["occlusions"][0]["lens"] == "back"


def test_camera_model_override_for_stitched_panoramas(theta_bag, tmp_path, capsys):
    out = tmp_path / "pano"
    code, _, err = run(
        ["convert", str(theta_bag), "-o", str(out), "-q", "--camera-model", "spherical=equirectangular"], capsys
    )
    assert code == 0, err
    ds = Dataset(out)
    cam = ds.camera_model(ds.episode_ids[0], "spherical")
    assert cam.model == "equirectangular" and cam.lenses is None and (cam.width, cam.height) == (1280, 640)
    assert ds.episode_meta(ds.episode_ids[0]).options["camera_models"] == {"spherical": "equirectangular"}
    code, _, err = run(["calibrate", str(out), "--camera", "fisheye"], capsys)
    (line,) = err.strip().splitlines()
    assert code == 2 and "camera 'fisheye'" in line and "not dual-fisheye images" in line


@pytest.mark.parametrize(
    ("flag", "message"),
    [
        ("spherical=cylindrical", "--camera-model: the model of 'spherical' must be one of dual_fisheye"),
        ("spherical=pinhole", "needs intrinsics in pixels"),
        ("thermal=dual_fisheye", "unknown camera 'thermal'"),
        ("spherical", "--camera-model expects KEY=VALUE"),
    ],
)
def test_bad_camera_model_flags_are_one_line(theta_bag, tmp_path, flag, message, capsys):
    code, _, err = run(["convert", str(theta_bag), "-o", str(tmp_path / "x"), "-q", "--camera-model", flag], capsys)
    (line,) = err.strip().splitlines()
    assert code == 2 and message in line
    assert not (tmp_path / "x" / "manifest.json").exists()


def test_calibrate_refuses_what_it_cannot_measure(tmp_path, capsys):
    code, _, err = run(["calibrate", str(tmp_path / "missing")], capsys)
    (line,) = err.strip().splitlines()
    assert code != 0 and "does not exist" in line
    code, _, err = run(["calibrate", str(tmp_path / "missing"), "--frames", "1"], capsys)
    assert code == 2 and "--frames must be at least 2" in err
