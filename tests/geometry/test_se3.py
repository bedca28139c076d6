import cv2
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from radioguide.geometry import (
    apply_transform,
    axis_angle_to_matrix,
    invert_transform,
    look_at,
    make_transform,
    matrix_to_axis_angle,
    rotation_angle,
)

vec = st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3)


@given(vec)
@settings(max_examples=50, deadline=None)
def test_rodrigues_matches_opencv(r):
    R = axis_angle_to_matrix(r)
    R_cv, _ = cv2.Rodrigues(np.asarray(r, dtype=np.float64))
    np.testing.assert_allclose(R, R_cv, atol=1e-12)
    if 1e-6 < np.linalg.norm(r) < np.pi - 1e-3:
        np.testing.assert_allclose(matrix_to_axis_angle(R), r, atol=1e-9)
        assert abs(rotation_angle(R) - np.linalg.norm(r)) < 1e-9


def test_axis_angle_near_pi_round_trips():
    r = np.array([0.0, 1.0, 0.0]) * (np.pi - 1e-8)
    np.testing.assert_allclose(axis_angle_to_matrix(matrix_to_axis_angle(axis_angle_to_matrix(r))),
                               axis_angle_to_matrix(r), atol=1e-7)


def test_invert_and_apply():
    rng = np.random.default_rng(0)
    T = make_transform(axis_angle_to_matrix(rng.normal(size=3)), rng.normal(size=3) * 50)
    p = rng.normal(size=(10, 3)) * 20
    np.testing.assert_allclose(apply_transform(invert_transform(T), apply_transform(T, p)), p,
                               atol=1e-10)
    np.testing.assert_allclose(invert_transform(T), np.linalg.inv(T), atol=1e-12)


def test_look_at_points_the_optical_axis():
    eye, target = np.array([10.0, -20.0, 100.0]), np.array([5.0, 3.0, 0.0])
    T = look_at(eye, target, np.array([0.0, 1.0, 0.0]))
    p_cam = apply_transform(invert_transform(T), target)
    assert abs(p_cam[0]) < 1e-9 and abs(p_cam[1]) < 1e-9 and p_cam[2] > 0
    assert np.isclose(np.linalg.det(T[:3, :3]), 1.0)
