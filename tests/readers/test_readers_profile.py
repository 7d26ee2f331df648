"""Profiles: loading and validation, and binding roles to a recording's topics."""

from __future__ import annotations

import pytest

from huron_data.errors import ProfileError
from huron_data.readers import load_profile, open_recording, resolve_roles
from tests.bagfactory import write_ros1

ODOM = "nav_msgs/msg/Odometry"


def test_huron_profile_contents():
    p = load_profile("huron")
    assert p.name == "huron"
    assert set(p.roles) == {
        "spherical",
        "fisheye",
        "spherical_info",
        "fisheye_info",
        "scan",
        "odometry",
        "bumper",
        "ar_detections",
        "cmd_vel",
        "tf",
        "tf_static",
    }
    assert p.require_any == ["odometry", "scan", "spherical", "fisheye"]
    assert not any(r.required for r in p.roles.values())
    assert not p.roles["tf"].by_type and not p.roles["tf_static"].by_type
    assert p.roles["odometry"].topics[0] == "/odometry" and "/encoder" in p.roles["odometry"].topics
    sph = p.cameras["spherical"]  # the RICOH THETA S raw image (docs/CAMERAS.md)
    assert sph.model == "dual_fisheye" and [lens.yaw_deg for lens in sph.lenses] == [0.0, 180.0]
    assert sph.occlusions[0].lens == "back" and sph.mount_height_m == 0.35 and sph.intrinsics is None
    assert (sph.width, sph.height, sph.frame_id) == (1280, 640, "theta_link")
    assert p.roles["fisheye_info"].kind == "camera_info" and not p.roles["fisheye_info"].by_type
    fisheye = p.cameras["fisheye"]
    assert fisheye.model == "equidistant" and fisheye.frame_id == "fisheye_optical" and fisheye.fov_deg == 170
    assert fisheye.intrinsics is not None and (fisheye.intrinsics.fx, fisheye.intrinsics.cx) == (155.0, 320.0)
    optical = next(e for e in p.extrinsics if e.child == "fisheye_optical")
    assert optical.parent == "fisheye_link" and optical.translation == (0.0, 0.0, 0.0)
    # rpy (-pi/2, 0, -pi/2): the optical frame's z along the link's x, its x along the link's -y
    assert optical.rotation == pytest.approx((-0.5, 0.5, -0.5, 0.5))
    assert optical.edge() == {
        "parent": "fisheye_link",
        "child": "fisheye_optical",
        "xyz": [0.0, 0.0, 0.0],
        "quat": list(optical.rotation),
    }
    assert p.ar_detections["frame_id"] == "fisheye_optical"
    assert p.roles["ar_detections"].kind == "ar_detections"


def test_name_match_on_real_bag(realbags):
    with open_recording(realbags / "tilt_laser.bag") as rec:
        roles = resolve_roles(rec, load_profile("huron"))
    assert roles["scan"].topic == "/scan" and roles["scan"].how == "name"
    assert roles["tf"].msgtype == "tf/msg/tfMessage"


def test_encoder_name_match_and_commands_by_name_only(realbags):
    with open_recording(realbags / "husky_gps_data.bag") as rec:
        roles = resolve_roles(rec, load_profile("huron"))
        assert roles["cmd_vel"].topic == "/husky/cmd_vel" and roles["cmd_vel"].how == "name"
        override = resolve_roles(rec, load_profile("huron"), {"cmd_vel": "/comp_cmd_vel"})
    assert roles["odometry"].topic == "/encoder" and roles["odometry"].how == "name"
    assert override["cmd_vel"].how == "override" and override["cmd_vel"].topic == "/comp_cmd_vel"


def test_type_match(tmp_path):
    bag = write_ros1(
        tmp_path / "a.bag", {"/robot/wheels": ODOM, "/ar_pose_marker": "ar_track_alvar_msgs/msg/AlvarMarkers"}, 3
    )
    with open_recording(bag) as rec:
        roles = resolve_roles(rec, load_profile("huron"))
    assert roles["odometry"].topic == "/robot/wheels" and roles["odometry"].how == "type"
    assert roles["ar_detections"].how == "name"


def test_ambiguous_by_type(tmp_path):
    bag = write_ros1(tmp_path / "a.bag", {"/a": ODOM, "/b": ODOM}, 3)
    with open_recording(bag) as rec:
        with pytest.raises(
            ProfileError,
            match=r"role odometry is ambiguous in .*a\.bag: /a \(nav_msgs/msg/Odometry, 3 msgs\), "
            r"/b \(nav_msgs/msg/Odometry, 3 msgs\); choose with topics=\{'odometry': '/a'\}",
        ):
            resolve_roles(rec, load_profile("huron"))
        assert resolve_roles(rec, load_profile("huron"), {"odometry": "/b"})["odometry"].topic == "/b"


def test_candidate_name_with_wrong_type(tmp_path):
    bag = write_ros1(tmp_path / "a.bag", {"/scan": ODOM}, 2)
    with open_recording(bag) as rec:
        with pytest.raises(
            ProfileError,
            match=r"topic /scan in .*a\.bag has type nav_msgs/msg/Odometry; "
            r"role scan accepts sensor_msgs/msg/LaserScan; pass topics=\{'scan': '/other'\} or profile=FILE",
        ):
            resolve_roles(rec, load_profile("huron"))


def test_require_any_failure(tmp_path):
    bag = write_ros1(tmp_path / "a.bag", {"/bumper": "ca_msgs/msg/Bumper"}, 2)
    with open_recording(bag) as rec:
        with pytest.raises(
            ProfileError,
            match=r"has none of the roles odometry, scan, spherical, fisheye.*/bumper \(ca_msgs/msg/Bumper, 2 msgs\)"
            r".*topics=\{'ROLE': '/name'\} or profile=FILE",
        ):
            resolve_roles(rec, load_profile("huron"))


def test_explicit_roles_count_for_require_any(tmp_path):
    """A recording with none of require_any's roles converts when the user binds its roles (issue 21, item 5)."""
    bag = write_ros1(tmp_path / "a.bag", {"/bumper": "ca_msgs/msg/Bumper"}, 2)
    with open_recording(bag) as rec:
        bindings = resolve_roles(rec, load_profile("huron"), {"bumper": "/bumper"})
    assert list(bindings) == ["bumper"] and bindings["bumper"].how == "override"


def test_override_errors(tmp_path):
    bag = write_ros1(tmp_path / "a.bag", {"/odom": ODOM, "/bumper": "ca_msgs/msg/Bumper"}, 2)
    profile = load_profile("huron")
    with open_recording(bag) as rec:
        with pytest.raises(
            ProfileError, match=r"no role 'lidar'; roles are spherical, fisheye, spherical_info, fisheye_info, scan"
        ):
            resolve_roles(rec, profile, {"lidar": "/odom"})
        with pytest.raises(
            ProfileError, match=r"has no topic /nope; it has /bumper \(ca_msgs/msg/Bumper, 2 msgs\), /odom"
        ):
            resolve_roles(rec, profile, {"odometry": "/nope"})
        with pytest.raises(
            ProfileError,
            match=r"topics=\{'odometry': '/bumper'\}: topic /bumper .* has type ca_msgs/msg/Bumper; "
            r"role odometry accepts nav_msgs/msg/Odometry",
        ):
            resolve_roles(rec, profile, {"odometry": "/bumper"})


CUSTOM_PROFILE = """
name: strict
require_any: [odometry]
roles:
  odometry: {kind: odometry, topics: [/odom], types: [nav_msgs/Odometry], required: false}
  scan: {kind: scan, topics: [/scan], types: [sensor_msgs/msg/LaserScan], required: true, by_type: false}
"""


def test_missing_required_role(tmp_path):
    profile_file = tmp_path / "strict.yaml"
    profile_file.write_text(CUSTOM_PROFILE)
    profile = load_profile(profile_file)
    assert profile.roles["odometry"].types == ("nav_msgs/msg/Odometry",)
    bag = write_ros1(tmp_path / "a.bag", {"/odom": ODOM}, 2)
    with open_recording(bag) as rec:
        with pytest.raises(
            ProfileError,
            match=r"required role scan \(sensor_msgs/msg/LaserScan; names tried: /scan\) is not in .*a\.bag; "
            r"it has /odom \(nav_msgs/msg/Odometry, 2 msgs\); pass topics=\{'scan': '/name'\}",
        ):
            resolve_roles(rec, profile)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("roles: [1, 2]", r"'roles' must be a non-empty mapping"),
        ("require_any: []", r"roles is missing"),
        (
            "colour: red\nroles: {odometry: {kind: odometry, topics: [/odom], types: [nav_msgs/msg/Odometry]}}",
            r"colour is not a known key",
        ),
        ("roles: {odometry: {kind: odometry, topics: [/odom]}}", r"roles\.odometry\.types is missing"),
        (
            "roles: {odometry: {kind: wheels, topics: [/odom], types: [nav_msgs/msg/Odometry]}}",
            r"roles\.odometry\.kind is 'wheels'",
        ),
        (
            "roles: {odometry: {kind: odometry, topics: [/odom], types: [nav_msgs/msg/Odometry], requird: true}}",
            r"roles\.odometry\.requird is not a known key",
        ),
        (
            "require_any: [scan]\nroles: {odometry: {kind: odometry, topics: [/odom], types: [nav_msgs/msg/Odometry]}}",
            r"require_any names 'scan'",
        ),
        (
            "roles: {odometry: {kind: odometry, topics: [/odom], types: [nav_msgs/msg/Odometry]}}\n"
            "extrinsics: [{parent: a, child: b, xyz: [0, 0]}]",
            r"extrinsics\[0\]\.xyz must be a list of 3 numbers.*exactly one of rpy",
        ),
        ("roles: {odometry: [", r"could not be read as YAML"),
    ],
)
def test_malformed_profile(tmp_path, text, match):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ProfileError, match=rf"profile .*bad\.yaml .*{match}"):
        load_profile(path)


def test_episode_datasets_pick_their_profile(tmp_path, capsys):
    """RLDS and LeRobot copies of HuRoN convert without --profile: their own metadata names the dataset (issue 21,
    item 6); an explicit profile with a steps section is kept, and bags keep the huron profile."""
    from pathlib import Path

    from cli.main import main
    from huron_data.convert import ConvertOptions, run_convert
    from huron_data.format.reader import Dataset

    data = Path(__file__).resolve().parents[1] / "data"
    for src, picked in (
        (data / "rlds", "oxe_sac_son"),
        (data / "lerobot_v30" / "berkeley_gnm_sac_son", "lerobot_sac_son"),
        (data / "lerobot_v21" / "berkeley_gnm_sac_son", "lerobot_sac_son"),
    ):
        out = tmp_path / f"{src.parent.name}_{src.name}"
        report = run_convert(out, ConvertOptions(inputs=(str(src),)), progress=False)
        assert report.ok and len(report.done) == 3
        assert (
            report.warnings[0] == f"profile {picked!r} picked by the inputs' own metadata (berkeley_gnm_sac_son); "
            "profile=NAME overrides it"
        )
        assert Dataset(out).manifest.profile == picked
    with pytest.raises(SystemExit) as done:
        main(["convert", str(data / "rlds"), "-o", str(tmp_path / "cli"), "-q"])
    assert done.value.code in (0, None)
    assert (
        "note: profile 'oxe_sac_son' picked by the inputs' own metadata (berkeley_gnm_sac_son); --profile overrides it"
    ) in capsys.readouterr().err
    bag = write_ros1(tmp_path / "a.bag", {"/odom": ODOM}, 3)
    report = run_convert(tmp_path / "bag", ConvertOptions(inputs=(str(bag),)), progress=False)
    assert report.ok and not report.warnings and Dataset(tmp_path / "bag").manifest.profile == "huron"
