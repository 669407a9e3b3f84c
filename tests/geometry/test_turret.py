"""Turret kinematics: exact inverse of the forward model, typed unreachables, servo steps."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from laserturret.config import TurretConfig
from laserturret.errors import UnreachableError
from laserturret.geometry.planes import FLOOR, Plane
from laserturret.geometry.turret import (
    SERVOS,
    JointAngles,
    JointLimits,
    ServoName,
    Turret,
    TurretUnreachableError,
    Unreachable,
    UnreachableReason,
)
from laserturret.runtime.compose import build_turret

EXACT_M = 1e-9

OFFSET = build_turret(TurretConfig())  # thesis second model: H 0.30, T 0.075
COAXIAL = build_turret(TurretConfig(model="coaxial"))
TALL_OFFSET = build_turret(TurretConfig(height_m=1.2, offset_m=0.2))
MODELS = {"offset": OFFSET, "coaxial": COAXIAL, "tall_offset": TALL_OFFSET}

model_name = st.sampled_from(sorted(MODELS))
pan_in_limits = st.floats(math.radians(-149.9), math.radians(149.9))
unit = st.floats(0.0, 1.0)


def _polar(r: float, pan: float, z: float = 0.0) -> tuple[float, float, float]:
    return (r * math.cos(pan), r * math.sin(pan), z)


def _reach_m(turret: Turret, z_m: float) -> tuple[float, float]:
    """A floor-distance band on the plane at ``z_m`` that the turret can certainly hit."""
    drop = turret.height_m - z_m
    far = min(turret.max_range_m - 1e-6, drop * math.tan(math.radians(80.0)))
    return turret.offset_m + 0.05, far


def _assert_hits(turret: Turret, target: tuple[float, float, float], plane: Plane) -> None:
    joints = turret.inverse_on_plane(target, plane)
    hit = turret.hit(joints, plane)
    assert hit is not None
    assert float(np.linalg.norm(hit - np.asarray(target))) < EXACT_M


# --- forward(inverse(p)) == p --------------------------------------------------------


@settings(max_examples=150)
@given(model_name, unit, pan_in_limits)
def test_floor_round_trip_is_exact(name: str, u: float, pan: float) -> None:
    turret = MODELS[name]
    lo, hi = _reach_m(turret, 0.0)
    _assert_hits(turret, _polar(lo + u * (hi - lo), pan), FLOOR)


@settings(max_examples=150)
@given(model_name, st.floats(-1.5, 0.2), unit, pan_in_limits)
def test_plane_at_height_round_trip_is_exact(name: str, z: float, u: float, pan: float) -> None:
    turret = MODELS[name]
    z = min(z, turret.height_m - 0.1)
    lo, hi = _reach_m(turret, z)
    _assert_hits(turret, _polar(lo + u * (hi - lo), pan, z), Plane.horizontal(z))


@settings(max_examples=150)
@given(
    model_name,
    st.floats(1.0, 5.0),
    st.floats(math.radians(-100), math.radians(100)),
    st.floats(-0.8, 0.8),
    unit,
)
def test_wall_round_trip_is_exact(
    name: str, dist: float, azimuth: float, along: float, u: float
) -> None:
    """Any vertical wall facing the turret, the target below the beam's horizon."""
    turret = MODELS[name]
    normal = (-math.cos(azimuth), -math.sin(azimuth), 0.0)
    foot = (dist * math.cos(azimuth), dist * math.sin(azimuth), 0.0)
    wall = Plane.make(foot, normal)
    x = foot[0] - along * dist * math.sin(azimuth)
    y = foot[1] + along * dist * math.cos(azimuth)
    top = turret.height_m - math.hypot(x, y) / math.tan(math.radians(80.0))
    z = -0.5 + u * (top + 0.5)
    _assert_hits(turret, (x, y, z), wall)


def test_configured_wall_round_trip() -> None:
    assert OFFSET.wall is not None
    _assert_hits(OFFSET, (3.0, 0.5, 0.2), OFFSET.wall)


@settings(max_examples=100)
@given(model_name, st.floats(0.0, math.radians(80)), pan_in_limits)
def test_inverse_of_forward_recovers_joints(name: str, tilt: float, pan: float) -> None:
    turret = MODELS[name]
    hit = turret.hit(JointAngles(pan, tilt))
    assert hit is not None
    reach = math.hypot(hit[0], hit[1])
    if reach < 1e-6 or reach > turret.max_range_m:  # pan undefined / out of range
        return
    j = turret.inverse(hit)
    assert j.tilt_rad == pytest.approx(tilt, abs=1e-9)
    assert math.remainder(j.pan_rad - pan, math.tau) == pytest.approx(0.0, abs=1e-9)


# --- the forward model itself --------------------------------------------------------


@given(model_name, st.floats(-math.pi, math.pi), st.floats(-math.pi, math.pi))
def test_beam_is_tangent_to_the_offset_circle(name: str, pan: float, tilt: float) -> None:
    """Unit direction; origin T from the tilt axis, the arm perpendicular to the beam."""
    turret = MODELS[name]
    b = turret.beam(JointAngles(pan, tilt))
    arm = b.origin - np.array([0.0, 0.0, turret.height_m])
    assert float(np.linalg.norm(b.direction)) == pytest.approx(1.0)
    assert float(np.linalg.norm(arm)) == pytest.approx(turret.offset_m)
    assert float(arm @ b.direction) == pytest.approx(0.0, abs=1e-12)
    # The beam stays in the vertical plane through the pan axis at angle pan.
    side = np.array([-math.sin(pan), math.cos(pan), 0.0])
    assert float(b.origin @ side) == pytest.approx(0.0, abs=1e-12)
    assert float(b.direction @ side) == pytest.approx(0.0, abs=1e-12)


def test_joint_convention() -> None:
    down = OFFSET.beam(JointAngles(0.0, 0.0))
    np.testing.assert_allclose(down.direction, [0.0, 0.0, -1.0], atol=1e-15)
    np.testing.assert_allclose(down.origin, [0.075, 0.0, 0.30], atol=1e-15)
    level = OFFSET.beam(JointAngles(math.pi / 2, math.pi / 2))
    np.testing.assert_allclose(level.direction, [0.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(level.origin, [0.0, 0.0, 0.375], atol=1e-15)


def test_coaxial_beam_passes_through_tilt_axis() -> None:
    b = COAXIAL.beam(JointAngles(0.3, 1.0))
    np.testing.assert_allclose(b.origin, [0.0, 0.0, 0.30])


def test_coaxial_matches_thesis_eq_1_8() -> None:
    """tilt = atan(L / (H - z)) for the first model."""
    j = COAXIAL.inverse((1.2, 0.5, 0.1))
    assert j.tilt_rad == pytest.approx(math.atan(1.3 / 0.2))
    assert j.pan_rad == pytest.approx(math.atan2(0.5, 1.2))


def test_hit_none_when_beam_misses_plane_in_front() -> None:
    assert OFFSET.hit(JointAngles(0.0, math.pi / 2)) is None  # level: parallel to the floor
    assert OFFSET.hit(JointAngles(0.0, 2.0)) is None  # points up
    assert OFFSET.wall is not None
    assert OFFSET.hit(JointAngles(math.pi, 1.0), OFFSET.wall) is None  # wall behind


def test_hit_batch_matches_scalar() -> None:
    pan = np.array([0.0, 1.0, -2.0, 0.5])
    tilt = np.array([0.3, 1.2, 1.5, 1.7])
    batch = OFFSET.hit_batch(pan, tilt)
    for i in range(len(pan)):
        one = OFFSET.hit(JointAngles(float(pan[i]), float(tilt[i])))
        if one is None:
            assert np.isnan(batch[i]).all()
        else:
            np.testing.assert_allclose(batch[i], one, atol=1e-12)


# --- the thesis' approximation tilt2 = atan(D / T) -----------------------------------


def _thesis_ik(turret: Turret, x: float, y: float, z: float) -> JointAngles:
    """Listing B.2 / eq. 1.11-1.16 (its tilt already equals our convention)."""
    dz = turret.height_m - z
    b = math.hypot(x, y)
    c = math.hypot(dz, b)
    tilt = -math.pi / 2 + math.atan2(b, dz) + math.atan2(c, turret.offset_m)
    return JointAngles(math.atan2(y, x), tilt)


def _floor_errors_mm(turret: Turret, radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    thesis, exact = [], []
    for r in radii:
        for pan in np.linspace(-2.5, 2.5, 7):
            p = np.array(_polar(float(r), float(pan)))
            h_thesis = turret.hit(_thesis_ik(turret, *p))
            h_exact = turret.hit(turret.inverse(p))
            assert h_thesis is not None and h_exact is not None
            thesis.append(np.linalg.norm(h_thesis - p) * 1000)
            exact.append(np.linalg.norm(h_exact - p) * 1000)
    return np.array(thesis), np.array(exact)


def test_thesis_tilt2_is_off_by_millimetres_exact_is_exact() -> None:
    """Across the floor workspace (0.2-7 m, all pan) of the default offset turret.

    The thesis' formula overshoots by 1.7 mm at 0.2 m, 0.54 mm at 1 m and 0.08 mm
    at 7 m; the exact solution lands on the target to float precision.
    """
    radii = np.array([0.2, 0.3, 0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 7.0])
    thesis, exact = _floor_errors_mm(OFFSET, radii)
    per_radius = thesis.reshape(len(radii), -1).max(axis=1)
    np.testing.assert_allclose(
        per_radius, [1.694, 1.397, 0.989, 0.543, 0.279, 0.187, 0.140, 0.112, 0.080], atol=2e-3
    )
    assert np.all(np.diff(per_radius) < 0)  # worst next to the turret
    assert exact.max() < EXACT_M * 1000


def test_thesis_tilt2_error_grows_with_the_offset() -> None:
    thesis, exact = _floor_errors_mm(TALL_OFFSET, np.array([0.5, 1.0, 3.0]))
    assert thesis.max() > 2.0  # T = 0.2 m at H = 1.2 m: 2.4 mm at 0.5 m
    assert exact.max() < EXACT_M * 1000


# --- unreachable targets -------------------------------------------------------------


@pytest.mark.parametrize(
    ("turret", "target", "reason"),
    [
        (OFFSET, (7.5, 0.0, 0.0), UnreachableReason.BEYOND_RANGE),
        (OFFSET, (0.05, 0.0, 0.30), UnreachableReason.INSIDE_OFFSET_CIRCLE),
        (COAXIAL, (0.0, 0.0, 0.30), UnreachableReason.INSIDE_OFFSET_CIRCLE),
        (OFFSET, (2.0, 0.0, 0.5), UnreachableReason.ABOVE_HORIZON),
        (COAXIAL, (2.0, 0.0, 0.30), UnreachableReason.ABOVE_HORIZON),
        (OFFSET, (-2.0, 0.1, 0.0), UnreachableReason.JOINT_LIMIT),  # pan beyond 150 deg
        (OFFSET, (0.05, 0.0, 0.0), UnreachableReason.JOINT_LIMIT),  # needs negative tilt
        (OFFSET, (4.0, 0.0, 0.25), UnreachableReason.JOINT_LIMIT),  # needs tilt > 88 deg
        (OFFSET, (math.nan, 0.0, 0.0), UnreachableReason.NON_FINITE),
        (OFFSET, (1.0, math.inf, 0.0), UnreachableReason.NON_FINITE),
    ],
)
def test_unreachable_is_typed(
    turret: Turret, target: tuple[float, float, float], reason: UnreachableReason
) -> None:
    result = turret.solve(target)
    assert isinstance(result, Unreachable)
    assert result.reason is reason
    with pytest.raises(TurretUnreachableError) as exc:
        turret.inverse(target)
    assert exc.value.reason is reason
    assert isinstance(exc.value, UnreachableError)
    assert reason.name.lower() in str(exc.value)


def test_wall_facing_away_is_behind_plane() -> None:
    away = Plane.make((3.0, 0.0, 0.0), (1.0, 0.0, 0.0))
    with pytest.raises(TurretUnreachableError) as exc:
        OFFSET.inverse_on_plane((3.0, 0.0, 0.1), away)
    assert exc.value.reason is UnreachableReason.BEHIND_PLANE


def test_target_off_the_plane_is_refused() -> None:
    with pytest.raises(ValueError, match="off the plane"):
        OFFSET.inverse_on_plane((1.0, 0.0, 0.01), FLOOR)


def test_reversed_pan_solution_used_within_limits() -> None:
    """With pan limited to +-90 deg and tilt allowed backwards, a target behind is hit."""
    limits = JointLimits(-math.pi / 2, math.pi / 2, -1.5, 1.5)
    for turret in (Turret(height_m=0.3, limits=limits), Turret(height_m=0.3, offset_m=0.075,
                                                               limits=limits)):
        j = turret.inverse((-2.0, 0.3, 0.0))
        assert abs(j.pan_rad) <= math.pi / 2 and j.tilt_rad < 0
        hit = turret.hit(j)
        assert hit is not None
        np.testing.assert_allclose(hit, [-2.0, 0.3, 0.0], atol=EXACT_M)


def test_results_never_carry_nan() -> None:
    rng = np.random.default_rng(1)
    for p in rng.uniform(-9, 9, size=(300, 3)):
        r = OFFSET.solve(p)
        if isinstance(r, JointAngles):
            assert math.isfinite(r.pan_rad) and math.isfinite(r.tilt_rad)


@settings(max_examples=60)
@given(
    model_name,
    st.lists(
        st.tuples(st.floats(-8, 8), st.floats(-8, 8), st.floats(-1, 1)), min_size=1, max_size=40
    ),
)
def test_batch_agrees_with_scalar(name: str, pts: list[tuple[float, float, float]]) -> None:
    turret = MODELS[name]
    batch = turret.inverse_batch(np.array(pts))
    for i, p in enumerate(pts):
        one = turret.solve(p)
        if isinstance(one, Unreachable):
            assert batch.reason[i] == one.reason
            assert math.isnan(batch.pan_rad[i]) and math.isnan(batch.tilt_rad[i])
        else:
            assert batch.reason[i] == 0
            assert batch.pan_rad[i] == pytest.approx(one.pan_rad, abs=1e-12)
            assert batch.tilt_rad[i] == pytest.approx(one.tilt_rad, abs=1e-12)


def test_batch_require_all() -> None:
    ok = OFFSET.inverse_batch(np.array([[1.0, 0.0, 0.0], [2.0, 1.0, 0.0]]))
    pan, tilt = ok.require_all()
    assert pan.shape == tilt.shape == (2,)
    bad = OFFSET.inverse_batch(np.array([[1.0, 0.0, 0.0], [9.0, 0.0, 0.0]]))
    assert bad.reachable.tolist() == [True, False]
    with pytest.raises(TurretUnreachableError, match="beyond_range"):
        bad.require_all()


def test_batch_handles_non_finite_rows() -> None:
    b = OFFSET.inverse_batch(np.array([[math.nan, 0.0, 0.0], [1.0, 0.0, 0.0]]))
    assert b.reason.tolist() == [UnreachableReason.NON_FINITE, 0]


# --- configuration -------------------------------------------------------------------


def test_from_config() -> None:
    assert OFFSET.model == "offset" and OFFSET.offset_m == 0.075
    assert COAXIAL.model == "coaxial" and COAXIAL.offset_m == 0.0
    assert OFFSET.limits.tilt_max_rad == pytest.approx(math.radians(88.0))
    assert OFFSET.servo is SERVOS["mx64"]


@pytest.mark.parametrize(
    "kwargs", [{"height_m": 0.0}, {"height_m": 0.3, "offset_m": -0.1},
               {"height_m": 0.3, "offset_m": 0.3}, {"height_m": 0.3, "max_range_m": 0.0}]
)
def test_bad_geometry_refused(kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        Turret(**kwargs)  # type: ignore[arg-type]


# --- servo quantization --------------------------------------------------------------


def test_servo_resolutions() -> None:
    assert math.degrees(SERVOS["ax12"].step_rad) == pytest.approx(300 / 1024)  # 0.29 deg
    assert math.degrees(SERVOS["mx64"].step_rad) == pytest.approx(360 / 4096)  # 0.088 deg


angle = st.floats(-3.0, 3.0)
servo_name = st.sampled_from(sorted(SERVOS))


@given(servo_name, angle, angle)
def test_quantization_is_monotonic(servo: ServoName, a: float, b: float) -> None:
    lo, hi = sorted((a, b))
    qa = OFFSET.quantize(JointAngles(lo, lo), servo)
    qb = OFFSET.quantize(JointAngles(hi, hi), servo)
    assert qa.pan_steps <= qb.pan_steps and qa.tilt_steps <= qb.tilt_steps


@given(servo_name, angle, angle)
def test_quantization_in_range_and_nearest(servo: ServoName, pan: float, tilt: float) -> None:
    q = OFFSET.quantize(JointAngles(pan, tilt), servo)
    lim, step = OFFSET.limits, SERVOS[servo].step_rad
    assert lim.contains(q.pan_rad, q.tilt_rad)
    assert q.pan_rad == q.pan_steps * step and q.tilt_rad == q.tilt_steps * step
    for want, got, lo, hi in ((pan, q.pan_rad, lim.pan_min_rad, lim.pan_max_rad),
                              (tilt, q.tilt_rad, lim.tilt_min_rad, lim.tilt_max_rad)):
        if lo + step <= want <= hi - step:
            assert abs(got - want) <= step / 2 + 1e-15
        else:
            assert abs(got - min(max(want, lo), hi)) <= step + 1e-15


def test_quantize_uses_configured_servo() -> None:
    q = OFFSET.quantize(JointAngles(0.1, 1.0))
    assert q.pan_steps == round(0.1 / SERVOS["mx64"].step_rad)


# --- dot displacement per servo step -------------------------------------------------


@pytest.mark.parametrize("turret", [OFFSET, COAXIAL])
@pytest.mark.parametrize("servo", ["ax12", "mx64"])
def test_pan_step_moves_dot_along_the_arc(turret: Turret, servo: ServoName) -> None:
    step = SERVOS[servo].step_rad
    for r in (1.0, 2.0, 4.0):
        s = turret.step_displacement((r, 0.0, 0.0), servo)
        assert s.pan_m == pytest.approx(2 * r * math.sin(step / 2), rel=1e-9)
        assert s.max_m == max(s.pan_m, s.tilt_m)


def test_displacement_grows_with_distance_and_mx64_is_finer() -> None:
    for servo in SERVOS:
        tilt = [OFFSET.step_displacement((r, 0.0, 0.0), servo).tilt_m
                for r in (1.0, 2.0, 3.0, 4.0)]
        assert np.all(np.diff(tilt) > 0)
    ax = OFFSET.step_displacement((3.0, 0.0, 0.0), "ax12")
    mx = OFFSET.step_displacement((3.0, 0.0, 0.0), "mx64")
    assert ax.tilt_m / mx.tilt_m == pytest.approx(10 / 3, rel=0.05)  # 3.33x the resolution


def test_tilt_step_displacement_matches_derivative() -> None:
    """d(dot)/d(tilt) = D^2 / (H - z) for the coaxial model on the floor."""
    r, h = 2.0, COAXIAL.height_m
    s = COAXIAL.step_displacement((r, 0.0, 0.0), "mx64")
    assert s.tilt_m == pytest.approx((r * r + h * h) / h * SERVOS["mx64"].step_rad, rel=0.02)


def test_step_displacement_batch_matches_scalar() -> None:
    pts = np.array([[1.0, 0.0, 0.0], [2.0, -1.5, 0.0], [0.01, 0.0, 0.0], [6.9, 0.0, 0.0]])
    pan_m, tilt_m = OFFSET.step_displacement_batch(pts, "ax12")
    for i, p in enumerate(pts):
        try:
            s = OFFSET.step_displacement(p, "ax12")
        except TurretUnreachableError:
            assert math.isnan(pan_m[i]) and math.isnan(tilt_m[i])
        else:
            assert pan_m[i] == pytest.approx(s.pan_m) and tilt_m[i] == pytest.approx(s.tilt_m)


def test_step_that_leaves_the_plane_is_infinite() -> None:
    steep = Turret(
        height_m=0.3, max_range_m=1000.0, limits=JointLimits(-3.0, 3.0, 0.0, math.pi / 2)
    )
    target = steep.hit(JointAngles(0.0, math.pi / 2 - SERVOS["ax12"].step_rad / 2))
    assert target is not None
    assert steep.step_displacement(target, "ax12").tilt_m == math.inf
