"""CameraSpec: a profile's camera typed (model, size, frame, intrinsics or lenses), its model and its declaration."""

from __future__ import annotations

import numpy as np
import pytest

from huron_data.cameras.models import CameraModelError, DualFisheye, Equidistant, Pinhole, model_from_params
from huron_data.cameras.spec import CameraSpec, Intrinsics
from huron_data.readers.profile import load_profile, with_camera_model


def test_the_huron_cameras_are_typed():
    cams = load_profile("huron").cameras
    theta, fisheye = cams["spherical"], cams["fisheye"]
    assert (theta.name, theta.model, theta.width, theta.height, theta.frame_id) == (
        "spherical",
        "dual_fisheye",
        1280,
        640,
        "theta_link",
    )
    assert [(lens.name, lens.cx, lens.rx, lens.fov_deg, lens.yaw_deg) for lens in theta.lenses] == [
        ("front", 0.25, 0.25, 190.0, 0.0),
        ("back", 0.75, 0.25, 190.0, 180.0),
    ]
    assert theta.occlusions[0].lens == "back" and len(theta.occlusions[0].polygon) == 12
    assert theta.intrinsics is None and theta.mount_height_m == 0.35
    assert fisheye.intrinsics == Intrinsics(155.0, 155.0, 320.0, 240.0)
    assert (fisheye.model, fisheye.fov_deg, fisheye.frame_id, fisheye.lenses) == (
        "equidistant",
        170.0,
        "fisheye_optical",
        (),
    )


def test_a_spec_is_its_model_and_its_declaration():
    theta = load_profile("huron").cameras["spherical"]
    model = theta.geometry(256, 128)
    assert isinstance(model, DualFisheye) and (model.width, model.height) == (256, 128)
    u, v = np.array([10.5, 64.0, 200.0]), np.array([64.0, 64.0, 30.0])
    reference = model_from_params(theta.params(), 256, 128)
    assert np.array_equal(model.rays(u, v)[0], reference.rays(u, v)[0])
    fisheye = load_profile("huron").cameras["fisheye"].geometry()
    assert isinstance(fisheye, Equidistant) and fisheye.fx == 155.0 and fisheye.width == 640
    decl = theta.params()
    decl["lenses"][0]["cx"] = 0.0  # a copy: the profile's spec is not changed through it
    assert theta.lenses[0].cx == 0.25 and theta.params()["lenses"][0]["cx"] == 0.25
    assert theta.params()["model"] == "dual_fisheye" and "mount_height_m" in theta.params()
    # a spec is a value, not a mapping: code reads its fields
    with pytest.raises(TypeError):
        theta["model"]  # type: ignore[index]


def test_a_pinhole_with_distortion_and_a_bad_declaration():
    spec = CameraSpec.from_declaration(
        "front",
        {
            "model": "pinhole",
            "width": 640,
            "height": 480,
            "frame_id": "cam",
            "f": 500,
            "cx": 320.5,
            "cy": 240.5,
            "distortion": "plumb_bob",
            "D": [0.1, -0.05, 0.0, 0.0, 0.0],
        },
    )
    assert spec.intrinsics == Intrinsics(500.0, 500.0, 320.5, 240.5, "plumb_bob", (0.1, -0.05, 0.0, 0.0, 0.0))
    model = spec.geometry()
    assert isinstance(model, Pinhole) and model.distorted
    with pytest.raises(CameraModelError, match=r"a pinhole camera needs cx"):
        CameraSpec.from_declaration("front", {"model": "pinhole", "width": 640, "height": 480, "fx": 500, "cy": 1})
    switched = with_camera_model(load_profile("huron").cameras["fisheye"].params(), "equirectangular")
    assert switched == {"width": 640, "height": 480, "frame_id": "fisheye_optical", "model": "equirectangular"}
    assert CameraSpec.from_declaration("fisheye", switched).model == "equirectangular"
