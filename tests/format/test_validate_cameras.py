"""validate checks every episode's camera model (issue 19, item 6): it builds, its lens circles lie in the image,
its validity mask is not empty, its frame is in the extrinsics, and its stored size is the first frame's.

The dataset is the one of test_validate.py (huron profile: the spherical camera is whatever model the profile
declares; the tests read it from the dataset and break the dual-fisheye lenses only where there are lenses).
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from huron_data.format.reader import Dataset
from huron_data.format.validate import validate_dataset
from tests.format.test_validate import EPISODE, edir


@pytest.fixture
def root(ds_root) -> Path:
    """A fresh copy of test_validate's sound dataset."""
    return ds_root


def edit_episode_json(root: Path, change) -> None:
    path = edir(root) / "episode.json"
    doc = json.loads(path.read_text())
    change(doc)
    path.write_text(json.dumps(doc, indent=2))


def edit_both(root: Path, change) -> None:
    """The same change in episode.json and in the manifest's entry: a dataset that agrees with itself but whose
    camera declaration is broken (as a hand-edited profile or an older tool could have made it)."""
    edit_episode_json(root, change)
    path = root / "manifest.json"
    doc = json.loads(path.read_text())
    change(doc["episodes"][EPISODE])
    path.write_text(json.dumps(doc, indent=2))


def run_validate(root: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "cli.main", "validate", str(root)], cwd=root.parent, capture_output=True, text=True
    )


def spherical(doc) -> dict:
    return doc["cameras"]["spherical"]


@pytest.fixture
def dual(root) -> Path:
    assert Dataset(root).episode_meta(EPISODE).cameras["spherical"].model == "dual_fisheye"  # the huron profile
    return root


def test_the_sound_dataset_has_no_camera_problem(root):
    assert validate_dataset(root) == []


def test_a_broken_lens_in_episode_json_is_reported_with_the_episode_and_key(dual):
    edit_episode_json(dual, lambda d: spherical(d)["lenses"][0].update(rx=-0.25))
    problems = validate_dataset(dual)
    assert len(problems) == 2, problems
    differs, camera = problems
    assert "episode.json differs from its entry in manifest.json at cameras.spherical.lenses[0].rx" in differs
    assert camera.startswith(
        f"episode {EPISODE}: camera spherical (episode.json): model 'dual_fisheye' cannot be built"
    )
    assert "lens 'front'" in camera and "rx" in camera and "(cameras.spherical)" in camera
    assert "re-run `huron-data convert --profile FILE`" in camera
    done = run_validate(dual)
    assert done.returncode == 1 and "Traceback" not in done.stderr
    lines = done.stderr.strip().splitlines()
    assert lines[-1] == f"{dual}: 2 problem(s)"
    assert sum("lens 'front'" in line for line in lines) == 1


@pytest.mark.parametrize(
    "change, pattern",
    [
        (
            lambda d: spherical(d)["lenses"][1].update(projection="fancy"),
            r"camera spherical: model 'dual_fisheye' cannot be built: lens 'back': projection 'fancy' is not one of "
            r"equidistant, equisolid, stereographic \(cameras\.spherical\); correct cameras\.spherical in the profile",
        ),
        (
            lambda d: spherical(d)["lenses"][0].pop("cx"),
            r"camera spherical: model 'dual_fisheye' cannot be built: lens 'front' lacks cx \(cameras\.spherical\)",
        ),
        (
            lambda d: spherical(d)["lenses"][0].update(cx=0.9),
            r"camera spherical: lens 'front' \(cameras\.spherical\.lenses\[0\]: cx 0\.9, cy 0\.5, rx 0\.25, ry 0\.5, "
            r"fractions of the image\) runs outside the image; correct cameras\.spherical in the profile",
        ),
        (
            lambda d: spherical(d)["occlusions"].append(
                {"lens": "back", "what": "tape", "polygon": [[0.4, -0.1], [1.1, -0.1], [1.1, 1.1], [0.4, 1.1]]}
            ),
            r"camera spherical: lens 'back' sees nothing \(its circle lies outside the image or under occlusions; "
            r"cameras\.spherical\.lenses\[1\]\)",
        ),
        (
            lambda d: spherical(d).update(frame_id="nowhere_link"),
            r"camera spherical: its frame 'nowhere_link' \(cameras\.spherical\.frame_id\) is not connected to "
            r"'base_link' by the episode's extrinsics",
        ),
        (
            lambda d: spherical(d).update(width=spherical(d)["width"] + 10),
            r"camera spherical: stored size \d+x\d+ \(cameras\.spherical\.width/height\) is not the first frame's "
            r"\d+x\d+; delete .* and re-run `huron-data convert`",
        ),
    ],
    ids=["projection", "missing key", "lens outside", "lens hidden", "frame", "size"],
)
def test_a_broken_camera_model_is_one_line_naming_episode_camera_and_key(dual, change, pattern):
    edit_both(dual, change)
    problems = validate_dataset(dual)
    assert len(problems) == 1, problems
    assert "\n" not in problems[0]
    assert re.fullmatch(f"episode {EPISODE}: " + pattern + ".*", problems[0]), problems[0]
    done = run_validate(dual)
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert done.stderr.strip().splitlines() == [f"problem: {problems[0]}", f"{dual}: 1 problem(s)"]


def test_an_empty_mask_is_reported(dual):
    whole = [[-0.1, -0.1], [1.1, -0.1], [1.1, 1.1], [-0.1, 1.1]]
    edit_both(
        dual,
        lambda d: spherical(d).update(
            occlusions=[{"lens": name, "what": "cap", "polygon": whole} for name in ("front", "back")]
        ),
    )
    (problem,) = validate_dataset(dual)
    assert problem.startswith(f"episode {EPISODE}: camera spherical: the validity mask is empty")


def test_an_intrinsics_camera_of_another_aspect_ratio_is_reported(root):
    cam = Dataset(root).episode_meta(EPISODE).cameras["fisheye"]
    assert cam.model == "equidistant"
    # declared at a calibration size: a frame of the same aspect ratio is a scaled copy and fine ...
    assert validate_dataset(root) == []
    edit_both(root, lambda d: d["cameras"]["fisheye"].update(height=d["cameras"]["fisheye"]["height"] // 2))
    (problem,) = validate_dataset(root)
    assert re.fullmatch(
        rf"episode {EPISODE}: camera fisheye: declared at \d+x\d+ \(cameras\.fisheye\.width/height, the intrinsics' "
        r"size\) but the first frame is \d+x\d+, another aspect ratio: .*",
        problem,
    ), problem


def test_info_shows_each_cameras_model(root):
    """``huron-data info``: per camera its model, size and frame; a dual fisheye its lenses (projection, field of
    view, centre, radius, where they look) and occlusions; an intrinsics camera its fov and focal length."""
    from click.testing import CliRunner

    from cli.main import cli

    meta = Dataset(root).episode_meta(EPISODE)
    result = CliRunner().invoke(cli, ["info", str(root)])
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    for name, cam in meta.cameras.items():
        (line,) = [ln for ln in lines if ln[10:].startswith(f"{name}: ")]
        assert f"{name}: {cam.model} {cam.width}x{cam.height}" in line and f"frame {cam.frame_id}" in line
        for lens in cam.lenses or []:
            proj, fov = lens.get("projection", "equidistant"), float(lens.get("fov_deg", 190.0))
            assert f"lens {lens['name']}: {proj}, {fov:g} deg" in line
        for occ in cam.occlusions or []:
            assert f"{occ.get('what', 'robot body')} ({occ['lens']})" in line
        if cam.fov_deg is not None:
            assert f"fov {cam.fov_deg:g} deg" in line
    assert sum(ln.startswith("cameras   ") for ln in lines) == 1  # the first camera's line; the others indented
    as_json = CliRunner().invoke(cli, ["info", str(root), "--json"])
    doc = json.loads(as_json.output)
    (variant,) = doc["cameras"]["spherical"]
    assert variant["camera"]["model"] == meta.cameras["spherical"].model
    assert variant["episodes"] == sorted(Dataset(root).episode_ids)
    assert doc["per_episode"][0]["cameras"] == {c: m.model for c, m in meta.cameras.items()}
