"""The head-finger pointing model: rays, floor and wall points, invalid cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from laserturret.config import Settings
from laserturret.config.geometry import BodyConfig, PointingConfig
from laserturret.geometry.frames import quat_from_axis_angle, quat_from_yaw, quat_multiply
from laserturret.geometry.planes import FLOOR, Plane
from laserturret.geometry.pointing import BodyMeasures, Miss
from laserturret.runtime.compose import build_body, build_pointing

SETTINGS = Settings()
MODEL = build_pointing(SETTINGS.body, SETTINGS.pointing)
WALL_AHEAD = Plane.make((3.0, 0.0, 0.0), (-1.0, 0.0, 0.0))


def floor_targets() -> st.SearchStrategy[tuple[float, float]]:
    r = st.floats(0.8, 6.9)
    a = st.floats(-math.pi, math.pi)
    return st.tuples(r, a).map(lambda ra: (ra[0] * math.cos(ra[1]), ra[0] * math.sin(ra[1])))


@given(floor_targets(), st.floats(-math.pi, math.pi), st.floats(-3, 3))
def test_pointing_at_a_floor_target_hits_it(
    xy: tuple[float, float], yaw_origin: float, roll: float
) -> None:
    model = build_pointing(
        SETTINGS.body, PointingConfig(yaw_origin_rad=yaw_origin)
    )
    target = np.array([xy[0], xy[1], 0.0])
    q = model.quat_pointing_at(target, roll_rad=roll)
    hit = model.floor_point(q)
    assert not isinstance(hit, Miss)
    np.testing.assert_allclose(hit, target, atol=1e-9)


def test_batch_rays_equal_single_rays() -> None:
    rng = np.random.default_rng(3)
    q = rng.normal(size=(40, 4))
    origins, dirs = MODEL.rays(q)
    for i in range(40):
        r = MODEL.ray(q[i])
        np.testing.assert_allclose(origins[i], r.origin)
        np.testing.assert_allclose(dirs[i], r.direction, atol=1e-12)
        assert math.isclose(float(np.linalg.norm(r.direction)), 1.0)


def test_ray_starts_at_eyes_and_passes_through_fingertip() -> None:
    q = MODEL.quat_pointing_at([2.0, 0.5, 0.0])
    r = MODEL.ray(q)
    b = MODEL.body
    np.testing.assert_allclose(r.origin, [0.0, 0.0, b.eye_height_m])
    fingertip = r.origin + r.fingertip_s * r.direction
    assert math.isclose(float(np.linalg.norm(fingertip - b.shoulder)), b.arm_length_m)


def test_default_mount_makes_sensor_minus_y_the_arm() -> None:
    # metawear_ros convention: -90 deg about sensor z, so the arm is the sensor's -y.
    np.testing.assert_allclose(MODEL.arm_direction([0, 0, 0, 1.0]), [0.0, -1.0, 0.0], atol=1e-12)


def test_roll_about_the_arm_changes_nothing() -> None:
    q = MODEL.quat_pointing_at([1.5, -1.0, 0.0])
    arm_in_sensor = np.array([0.0, -1.0, 0.0])
    rolled = quat_multiply(q, quat_from_axis_angle(arm_in_sensor, 1.0))
    np.testing.assert_allclose(MODEL.ray(rolled).direction, MODEL.ray(q).direction, atol=1e-12)


def test_yaw_origin_reset_makes_current_heading_forward() -> None:
    imu_world_offset = quat_from_yaw(1.2)  # the IMU's yaw origin is arbitrary
    q = quat_multiply(imu_world_offset, MODEL.quat_pointing_at([2.0, 0.0, 0.0]))
    reset = MODEL.with_yaw_origin_reset(q)
    arm = reset.arm_direction(q)
    assert abs(arm[1]) < 1e-12 and arm[0] > 0
    assert not math.isclose(MODEL.arm_direction(q)[1], 0.0, abs_tol=1e-3)


def test_no_point_when_ray_is_parallel() -> None:
    flat = MODEL.quat_pointing_at([3.0, 0.0, MODEL.body.eye_height_m])
    assert MODEL.floor_point(flat) is Miss.PARALLEL


@given(st.floats(0.01, 1.5), st.floats(-math.pi, math.pi))
def test_no_point_when_pointing_above_horizon(elevation: float, heading: float) -> None:
    e = MODEL.body.eye
    target = e + np.array([math.cos(heading), math.sin(heading), math.tan(elevation)])
    q = MODEL.quat_pointing_at(target)
    assert MODEL.floor_point(q) is Miss.ABOVE_HORIZON


def test_no_point_when_wall_is_behind_the_user() -> None:
    q = MODEL.quat_pointing_at([3.0, 0.0, 1.0])
    hit = MODEL.intersect(MODEL.ray(q), WALL_AHEAD)
    assert not isinstance(hit, Miss)
    behind = Plane.make((-2.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    assert MODEL.intersect(MODEL.ray(q), behind) is Miss.BEHIND


def test_no_point_when_surface_is_between_eye_and_fingertip() -> None:
    q = MODEL.quat_pointing_at([3.0, 0.0, 1.0])
    close = Plane.make((0.2, 0.0, 0.0), (-1.0, 0.0, 0.0))
    assert MODEL.intersect(MODEL.ray(q), close) is Miss.BEHIND


@given(st.floats(7.01, 50.0), st.floats(-math.pi, math.pi))
def test_no_point_beyond_max_range(dist: float, heading: float) -> None:
    target = [dist * math.cos(heading), dist * math.sin(heading), 0.0]
    assert MODEL.floor_point(MODEL.quat_pointing_at(target)) is Miss.OUT_OF_RANGE


@given(st.floats(-1.5, 1.5), st.floats(0.0, 2.0))
def test_wall_point_round_trip(y: float, z: float) -> None:
    target = np.array([3.0, y, z])
    assume(np.linalg.norm(target - MODEL.body.eye) > 1.0)
    hit = MODEL.intersect(MODEL.ray(MODEL.quat_pointing_at(target)), WALL_AHEAD)
    assert not isinstance(hit, Miss)
    np.testing.assert_allclose(hit, target, atol=1e-9)


def test_body_from_height_scales_linearly() -> None:
    a = BodyMeasures.from_height(1.60)
    b = BodyMeasures.from_height(2.00)
    assert math.isclose(b.eye_height_m / a.eye_height_m, 2.0 / 1.6)
    assert math.isclose(b.arm_length_m / a.arm_length_m, 2.0 / 1.6)
    assert a.shoulder_y_m < 0  # right arm: y points left


def test_explicit_measures_override_derived_ones() -> None:
    cfg = BodyConfig(height_m=1.8, eye_height_m=1.69, shoulder_height_m=1.47,
                     shoulder_to_wrist_m=0.51, wrist_to_fingertip_m=0.18, handedness="left",
                     shoulder_lateral_m=0.18)
    b = build_body(cfg)
    assert (b.eye_height_m, b.shoulder_height_m, b.arm_length_m) == (1.69, 1.47, 0.69)
    assert b.shoulder_y_m == 0.18
    assert build_body(BodyConfig(handedness="ignore")).shoulder_y_m == 0.0


@pytest.mark.parametrize(
    ("key", "value"),
    [("imu_mount_quat", (0, 0, 0, 0)), ("imu_mount_quat", (0, 0, math.nan, 1)),
     ("arm_axis", (0, 0, 0)), ("arm_axis", (math.inf, 0, 0)), ("yaw_origin_rad", math.nan)],
)
def test_unusable_mounting_is_a_config_error_naming_the_key(key: str, value: object) -> None:
    with pytest.raises(ValueError, match=key):
        PointingConfig.model_validate({key: value})


def test_floor_is_default_surface() -> None:
    q = MODEL.quat_pointing_at([2.0, 1.0, 0.0])
    assert np.allclose(MODEL.intersect(MODEL.ray(q)), MODEL.intersect(MODEL.ray(q), FLOOR))
