"""Turret calibration fit: exact marks recovered, disagreement and degeneracy refused."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from laserturret.geometry.calibration import (
    Aim,
    CalibrationError,
    check_mount,
    corrected_zero_offset_deg,
    fit_turret,
    floor_hits,
    up_in_sensor,
)
from laserturret.geometry.turret import JointAngles, Turret

# Marks as a user lays them out: near, middle and far, left and right (0.8 to 2.7 m).
MARKS = (("A", 0.8, 0.0), ("B", 1.6, 0.6), ("C", 2.5, -0.9), ("D", 1.2, -0.5), ("E", 2.5, 1.0))


def aims_for(truth: Turret, d_pan: float, d_tilt: float,
             marks: tuple[tuple[str, float, float], ...] = MARKS) -> list[Aim]:
    """What a perfect user records: commanded = true joint angle - offset."""
    out = []
    for name, x, y in marks:
        j = truth.inverse((x, y, 0.0))
        out.append(Aim(name, x, y, j.pan_rad - d_pan, j.tilt_rad - d_tilt))
    return out


def test_floor_hits_match_the_turret_kinematics() -> None:
    turret = Turret(height_m=0.31, offset_m=0.075)
    for pan, tilt in ((0.3, 0.9), (-2.0, 1.3), (1.0, 0.1)):
        hit = turret.hit(JointAngles(pan, tilt))
        assert hit is not None
        got = floor_hits(np.array([pan]), np.array([tilt]), 0.31, 0.075)[0]
        assert np.allclose(got, hit[:2], atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(d_pan=st.floats(-0.1, 0.1), d_tilt=st.floats(-0.1, 0.1),
       height=st.floats(0.2, 1.0), offset=st.floats(0.0, 0.1))
def test_exact_marks_give_back_the_truth(d_pan: float, d_tilt: float, height: float,
                                         offset: float) -> None:
    truth = Turret(height_m=height, offset_m=offset, max_range_m=10.0)
    fit = fit_turret(aims_for(truth, d_pan, d_tilt), height_m=0.3, offset_m=0.05,
                     fit_offset=True)
    assert fit.pan_offset_rad == pytest.approx(d_pan, abs=1e-6)
    assert fit.tilt_offset_rad == pytest.approx(d_tilt, abs=1e-6)
    assert fit.height_m == pytest.approx(height, abs=1e-6)
    assert fit.offset_m == pytest.approx(offset, abs=1e-6)
    assert fit.max_residual_m < 1e-6


def test_coaxial_fit_keeps_the_offset_and_reports_residuals() -> None:
    truth = Turret(height_m=0.42)
    fit = fit_turret(aims_for(truth, 0.02, -0.03)[:3], height_m=0.3, offset_m=0.0,
                     fit_offset=False)
    assert fit.offset_m == 0.0 and fit.height_m == pytest.approx(0.42, abs=1e-6)
    assert len(fit.residuals_m) == 3 and fit.names == ("A", "B", "C")


def test_a_misplaced_mark_is_named() -> None:
    truth = Turret(height_m=0.3, offset_m=0.075, max_range_m=10.0)
    aims = aims_for(truth, 0.01, 0.02)
    moved = aims[2]
    aims[2] = Aim(moved.name, moved.x_m + 0.25, moved.y_m, moved.pan_rad, moved.tilt_rad)
    with pytest.raises(CalibrationError, match=r"marks disagree: C") as exc:
        fit_turret(aims, height_m=0.3, offset_m=0.075, fit_offset=True)
    assert exc.value.disagreeing == ("C",)


def test_marks_at_one_distance_are_refused() -> None:
    truth = Turret(height_m=0.3)
    ring = tuple((f"M{k}", 1.5 * math.cos(a), 1.5 * math.sin(a))
                 for k, a in enumerate((0.0, 1.0, 2.0, -1.5)))
    with pytest.raises(CalibrationError, match="different distances"):
        fit_turret(aims_for(truth, 0.0, 0.0, ring), height_m=0.3, offset_m=0.0,
                   fit_offset=False)


def test_too_few_marks() -> None:
    with pytest.raises(CalibrationError, match="at least 3"):
        fit_turret(aims_for(Turret(height_m=0.3), 0.0, 0.0)[:2], height_m=0.3, offset_m=0.0,
                   fit_offset=False)


def test_corrected_zero_offset_inverts_the_joint_offset() -> None:
    # Tilt (direction -1): commanded 10 deg reached 12 deg.
    assert corrected_zero_offset_deg(90.0, -1, math.radians(2.0)) == pytest.approx(92.0)
    assert corrected_zero_offset_deg(0.0, 1, math.radians(-1.5)) == pytest.approx(1.5)


# --- IMU mounting ------------------------------------------------------------------------

DEFAULT_MOUNT = (0.0, 0.0, -math.sqrt(0.5), math.sqrt(0.5))


def _poses(mount: tuple[float, float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """World up in sensor axes for a hanging and a forward arm worn with ``mount``."""
    from laserturret.geometry.frames import quat_conjugate, quat_from_axis_angle, quat_multiply

    hanging_world_arm = quat_from_axis_angle([0.0, 1.0, 0.0], math.pi / 2)  # x -> -z
    out = []
    for world_arm in (hanging_world_arm, np.array([0.0, 0.0, 0.0, 1.0])):
        q_world_sensor = quat_multiply(world_arm, quat_conjugate(mount))
        out.append(up_in_sensor(q_world_sensor))
    return out[0], out[1]


def test_the_configured_mount_passes() -> None:
    hang, fwd = _poses(DEFAULT_MOUNT)
    check = check_mount(hang, fwd, DEFAULT_MOUNT, (1.0, 0.0, 0.0))
    assert check.ok and check.hanging_error_rad < 1e-9 and check.forward_error_rad < 1e-9
    assert np.allclose(check.suggested_quat, DEFAULT_MOUNT, atol=1e-9)


@given(yaw=st.sampled_from([0.0, math.pi / 2, math.pi, -math.pi / 2]),
       tilt=st.floats(-0.1, 0.1))
def test_a_wrong_mount_is_found_and_corrected(yaw: float, tilt: float) -> None:
    from laserturret.geometry.frames import quat_from_axis_angle

    truth = tuple(quat_from_axis_angle([0.3, 0.1, 1.0], yaw + 0.5 + tilt))
    hang, fwd = _poses(truth)  # type: ignore[arg-type]
    check = check_mount(hang, fwd, DEFAULT_MOUNT, (1.0, 0.0, 0.0))
    assert not check.ok
    again = check_mount(hang, fwd, check.suggested_quat, (1.0, 0.0, 0.0))
    assert again.ok and max(again.hanging_error_rad, again.forward_error_rad) < 1e-9


def test_two_alike_poses_are_refused() -> None:
    with pytest.raises(CalibrationError, match="look alike"):
        check_mount([0.0, 0.0, 1.0], [0.0, 0.05, 1.0], DEFAULT_MOUNT, (1.0, 0.0, 0.0))
