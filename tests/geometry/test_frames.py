"""Frames: quaternion algebra, rigid transforms and the relloc pose."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from laserturret.geometry.frames import (
    Pose4,
    Transform,
    quat_conjugate,
    quat_from_axis_angle,
    quat_from_matrix,
    quat_from_yaw,
    quat_multiply,
    quat_rotate,
    quat_rotate_point,
    quat_slerp,
    quat_to_matrix,
    quat_tuple,
    rot_z,
    wrap_angle,
)

finite = st.floats(-10, 10, allow_nan=False, allow_infinity=False)
angle = st.floats(-4 * math.pi, 4 * math.pi, allow_nan=False)
quats = arrays(np.float64, 4, elements=st.floats(-1, 1, allow_nan=False)).filter(
    lambda q: np.linalg.norm(q) > 0.1
)
poses = st.builds(Pose4, finite, finite, finite, st.floats(-math.pi, math.pi, exclude_max=True))
points = arrays(np.float64, (5, 3), elements=finite)


def test_yaw_quaternion_rotates_x_to_y() -> None:
    np.testing.assert_allclose(quat_rotate(quat_from_yaw(math.pi / 2), [1, 0, 0]), [0, 1, 0],
                               atol=1e-15)


def test_scalar_last_order() -> None:
    # (x, y, z, w): 180 deg about x flips y and z.
    np.testing.assert_allclose(quat_to_matrix([1.0, 0, 0, 0]), np.diag([1.0, -1, -1]))


@given(quats)
def test_matrix_is_a_rotation(q: np.ndarray) -> None:
    m = quat_to_matrix(q)
    np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(m) > 0.999


@given(quats, quats)
def test_product_composes_rotations(a: np.ndarray, b: np.ndarray) -> None:
    np.testing.assert_allclose(
        quat_to_matrix(quat_multiply(a, b)), quat_to_matrix(a) @ quat_to_matrix(b), atol=1e-12
    )


@given(quats)
def test_matrix_round_trip(q: np.ndarray) -> None:
    back = quat_from_matrix(quat_to_matrix(q))
    np.testing.assert_allclose(quat_to_matrix(back), quat_to_matrix(q), atol=1e-12)


@given(quats)
def test_conjugate_inverts(q: np.ndarray) -> None:
    u = q / np.linalg.norm(q)
    np.testing.assert_allclose(quat_multiply(u, quat_conjugate(u)), [0, 0, 0, 1], atol=1e-12)


def _rotation_angle(a: np.ndarray, b: np.ndarray) -> float:
    """The angle (radians) of the rotation taking ``a`` to ``b`` (unit quaternions)."""
    return 2.0 * math.acos(min(1.0, abs(float(np.dot(a, b)))))


@given(quats, quats, st.floats(0.0, 1.0))
def test_slerp_moves_along_the_shorter_arc_at_constant_rate(
    a: np.ndarray, b: np.ndarray, u: float
) -> None:
    qa, qb = a / np.linalg.norm(a), b / np.linalg.norm(b)
    m = np.array(quat_slerp(a, b, u))
    assert math.isclose(float(np.linalg.norm(m)), 1.0, abs_tol=1e-12)
    total = _rotation_angle(qa, qb)  # at most pi: the shorter way round
    assert _rotation_angle(qa, m) == pytest.approx(u * total, abs=1e-6)
    assert _rotation_angle(m, qb) == pytest.approx((1.0 - u) * total, abs=1e-6)


def test_slerp_ends_and_sign() -> None:
    a, b = quat_from_yaw(0.2), quat_from_yaw(1.0)
    np.testing.assert_allclose(quat_slerp(a, b, 0.0), a, atol=1e-15)
    np.testing.assert_allclose(quat_slerp(a, b, 1.0), b, atol=1e-15)
    np.testing.assert_allclose(quat_slerp(2.0 * a, 0.5 * b, 0.5), quat_from_yaw(0.6), atol=1e-12)
    with pytest.raises(ValueError, match="zero length"):
        quat_slerp(a, [0.0, 0.0, 0.0, 0.0], 0.5)
    np.testing.assert_allclose(quat_slerp(a, -b, 0.5), quat_from_yaw(0.6), atol=1e-12)
    # Nearly equal ends take the linear branch and still land on the arc.
    np.testing.assert_allclose(
        quat_slerp(a, quat_from_yaw(0.21), 0.5), quat_from_yaw(0.205), atol=1e-9
    )


@given(quats, arrays(np.float64, 3, elements=finite))
def test_rotate_point_matches_the_matrix_form(q: np.ndarray, v: np.ndarray) -> None:
    np.testing.assert_allclose(quat_rotate_point(q, v), quat_rotate(q, v), atol=1e-12)


def test_rotate_point_refuses_a_zero_quaternion() -> None:
    with pytest.raises(ValueError, match="zero length"):
        quat_rotate_point([0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0])


def test_quat_tuple_gives_plain_floats() -> None:
    t = quat_tuple(np.array([0.0, 0.0, 0.5, 0.5]))
    assert t == (0.0, 0.0, 0.5, 0.5) and all(type(c) is float for c in t)


def test_batch_matches_single() -> None:
    rng = np.random.default_rng(0)
    q = rng.normal(size=(20, 4))
    v = rng.normal(size=(20, 3))
    batch = quat_rotate(q, v)
    for i in range(20):
        np.testing.assert_allclose(batch[i], quat_rotate(q[i], v[i]))


@given(angle)
def test_wrap_angle_range(a: float) -> None:
    w = wrap_angle(a)
    assert -math.pi < w <= math.pi
    assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)
    assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-9)


def test_wrap_angle_is_minus_pi_exclusive_pi_inclusive() -> None:
    # The mobile-base role's promise, and the one convention everywhere.
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(-math.pi) == math.pi
    assert wrap_angle(3 * math.pi) == math.pi
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert math.isnan(wrap_angle(math.inf)) and math.isnan(wrap_angle(math.nan))
    assert Pose4.from_array([0.0, 0.0, 0.0, -math.pi]).yaw == math.pi


@given(poses, points)
def test_pose_inverse_undoes(p: Pose4, pts: np.ndarray) -> None:
    np.testing.assert_allclose(p.inverse().apply(p.apply(pts)), pts, atol=1e-9)


@given(poses, poses, points)
def test_pose_composition(a: Pose4, b: Pose4, pts: np.ndarray) -> None:
    np.testing.assert_allclose((a @ b).apply(pts), a.apply(b.apply(pts)), atol=1e-9)


@given(poses, points)
def test_pose_matches_transform(p: Pose4, pts: np.ndarray) -> None:
    np.testing.assert_allclose(p.to_transform().apply(pts), p.apply(pts), atol=1e-12)


@given(poses, poses, points)
def test_transform_compose_and_inverse(a: Pose4, b: Pose4, pts: np.ndarray) -> None:
    q = quat_from_axis_angle([1.0, 2.0, 0.5], a.yaw)
    ta = Transform.from_quat(q, [a.tx, a.ty, a.tz])
    tb = b.to_transform()
    np.testing.assert_allclose((ta @ tb).apply(pts), ta.apply(tb.apply(pts)), atol=1e-9)
    np.testing.assert_allclose((ta @ ta.inverse()).as_matrix(), np.eye(4), atol=1e-12)
    np.testing.assert_allclose(ta.apply_vector(pts), pts @ ta.rotation.T)


def test_pose_array_round_trip_wraps_yaw() -> None:
    p = Pose4.from_array([1.0, 2.0, 0.5, 3 * math.pi])
    assert p.yaw == math.pi  # (-pi, pi]: 3 pi wraps to +pi
    np.testing.assert_allclose(p.to_transform().rotation, rot_z(math.pi), atol=1e-12)
