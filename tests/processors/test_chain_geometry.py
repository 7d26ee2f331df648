"""Property tests of the SE(2)/SE(3) composition (:mod:`huron_data.geometry`) the chaining relies on."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from huron_data.geometry import (
    average_transforms,
    rotation_angle,
    se2_compose,
    se2_compose_many,
    se2_inverse,
    se2_to_se3,
    se3_compose,
    se3_from_pose,
    se3_inverse,
    se3_relative,
    se3_to_se2,
    wrap_angle,
)

coord = st.floats(-50, 50, allow_nan=False)
angle = st.floats(-np.pi, np.pi, allow_nan=False, exclude_max=True)
planar = st.tuples(coord, coord, angle).map(np.array)
unit = st.floats(-1, 1, allow_nan=False)
quat = (
    st.tuples(unit, unit, unit, unit)
    .filter(lambda q: np.linalg.norm(q) > 0.1)
    .map(lambda q: np.array(q) / np.linalg.norm(q))
)
spatial = st.tuples(st.tuples(coord, coord, coord).map(np.array), quat).map(lambda pq: se3_from_pose(*pq))


def _same_pose(a, b, tol=1e-7):
    return np.allclose(a[..., :2], b[..., :2], atol=tol) and np.allclose(wrap_angle(a[..., 2] - b[..., 2]), 0, atol=tol)


@settings(max_examples=40)
@given(spatial)
def test_se3_inverse_is_two_sided(t):
    assert np.allclose(t @ se3_inverse(t), np.eye(4), atol=1e-9)
    assert np.allclose(se3_inverse(t) @ t, np.eye(4), atol=1e-9)


@settings(max_examples=40)
@given(spatial, spatial, spatial)
def test_se3_composition_is_associative(a, b, c):
    assert np.allclose(se3_compose(se3_compose(a, b), c), se3_compose(a, se3_compose(b, c)), atol=1e-8)
    assert np.allclose(se3_relative(a, se3_compose(a, b)), b, atol=1e-8)


@settings(max_examples=40)
@given(planar, planar, planar)
def test_se2_composition_is_associative_and_matches_se3(a, b, c):
    left = se2_compose(se2_compose(a, b), c)
    assert _same_pose(left, se2_compose(a, se2_compose(b, c)), 1e-7)
    assert _same_pose(left, se2_compose_many(a, b, c), 1e-7)
    assert np.allclose(se2_to_se3(left), se2_to_se3(a) @ se2_to_se3(b) @ se2_to_se3(c), atol=1e-7)
    assert _same_pose(se2_compose(a, se2_inverse(a)), np.zeros(3), 1e-9)


@given(planar)
def test_planar_reduction_of_a_planar_se3_is_the_se2_pose(p):
    pose, tilt, z = se3_to_se2(se2_to_se3(p))
    assert _same_pose(pose, p, 1e-9)
    assert tilt < 1e-6 and abs(z) < 1e-12


@given(planar, planar)
def test_match_of_planar_anchors_is_their_se2_relative_pose(c, g):
    """T_mc . T_mg^-1 of two planar views of one tag = the goal anchor in the current anchor frame."""
    T_world_tag = se3_from_pose([3.0, -1.0, 0.4], [0.5, -0.5, -0.5, 0.5])
    T_mc = se3_inverse(se2_to_se3(c)) @ T_world_tag
    T_mg = se3_inverse(se2_to_se3(g)) @ T_world_tag
    pose, tilt, z = se3_to_se2(T_mc @ se3_inverse(T_mg))
    assert _same_pose(pose, se2_compose(se2_inverse(c), g), 1e-7)
    assert tilt < 1e-6 and abs(z) < 1e-9


@settings(max_examples=50)
@given(planar, st.floats(0.02, 1.2), st.floats(-np.pi, np.pi), st.floats(-0.5, 0.5))
def test_tilt_residual_detects_a_tilted_estimate(p, tilt, axis_angle, dz):
    axis = np.array([np.cos(axis_angle), np.sin(axis_angle), 0.0])
    q = np.r_[axis * np.sin(tilt / 2), np.cos(tilt / 2)]
    T = se2_to_se3(p) @ se3_from_pose([0.0, 0.0, dz], q)
    _, got_tilt, got_z = se3_to_se2(T)
    assert np.isclose(got_tilt, tilt, atol=1e-6)
    assert np.isclose(got_z, dz, atol=1e-9)


@settings(max_examples=40)
@given(st.lists(spatial, min_size=1, max_size=5))
def test_average_of_equal_transforms_is_that_transform(ts):
    t = ts[0]
    assert np.allclose(average_transforms(np.stack([t] * 3)), t, atol=1e-8)
    mean = average_transforms(np.stack(ts))
    assert np.allclose(mean[:3, :3] @ mean[:3, :3].T, np.eye(3), atol=1e-8)
    assert np.isclose(np.linalg.det(mean[:3, :3]), 1.0)


@given(quat, quat)
def test_rotation_angle_is_symmetric_and_zero_on_the_diagonal(a, b):
    ra, rb = se3_from_pose([0, 0, 0], a)[:3, :3], se3_from_pose([0, 0, 0], b)[:3, :3]
    assert np.isclose(rotation_angle(ra, rb), rotation_angle(rb, ra), atol=1e-7)
    assert rotation_angle(ra, ra) < 1e-6
