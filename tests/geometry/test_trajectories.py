"""Trajectories: the thesis' infinity shape, circle, polyline, constant-speed resampling."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from laserturret.config import TrajectoryConfig
from laserturret.geometry.trajectories import (
    circle,
    infinity,
    polyline,
    resample_constant_speed,
)
from laserturret.runtime.compose import build_infinity


def _listing_b6(center_cm: float, t_deg: float) -> tuple[float, float]:
    """Listing B.6 verbatim (centimetres in, metres out)."""
    rad = math.radians(t_deg)
    scale = 2 / (3 - math.cos(2 * rad))
    y = 100 * scale * math.cos(rad)
    x = center_cm + (100 * scale * math.sin(2 * rad) / 2)
    return x / 100.0, -y / 100.0


def test_default_is_250_points_over_5_s() -> None:
    traj = build_infinity(TrajectoryConfig())
    assert len(traj) == 250 and traj.rate_hz == 50.0
    assert traj.duration_s == pytest.approx(5.0)
    assert traj.points_base.shape == (250, 3)
    assert np.all(traj.points_base[:, 2] == 0.0)


def test_relloc_draws_the_shape_loops_times() -> None:
    one = build_infinity(TrajectoryConfig())
    three = build_infinity(TrajectoryConfig(loops=3))
    assert len(three) == 750 and three.duration_s == pytest.approx(15.0)
    for k in range(3):
        np.testing.assert_array_equal(three.points_base[250 * k:250 * (k + 1)], one.points_base)


def test_infinity_matches_listing_b6() -> None:
    """One loop from t = -90 deg in equal steps, size 1 m = the listing's 100 cm."""
    traj = infinity((1.5, 0.0), 1.0, 5.0, 50.0)
    step = 360.0 / 250
    want = np.array([_listing_b6(150.0, -90.0 + k * step) for k in range(250)])
    np.testing.assert_allclose(traj.points_base[:, :2], want, atol=1e-12)


@given(st.floats(-3, 3), st.floats(-3, 3), st.floats(0.1, 3.0), st.floats(0.5, 2.0))
def test_infinity_centre_and_extent(cx: float, cy: float, size: float, z: float) -> None:
    traj = infinity((cx, cy), size, 8.0, 50.0, z_m=z)
    p = traj.points_base
    np.testing.assert_allclose(p[0], [cx, cy, z], atol=1e-12)  # starts at the crossing
    assert np.abs(p[:, 1] - cy).max() == pytest.approx(size, rel=1e-6)
    assert np.abs(p[:, 0] - cx).max() == pytest.approx(size / (2 * math.sqrt(2)), rel=1e-3)
    assert np.all(p[:, 2] == z)


def test_infinity_is_closed_and_symmetric() -> None:
    p = infinity((0.0, 0.0), 1.0, 4.0, 100.0).points_base[:, :2]
    # The next point after the last one is the first: the loop closes smoothly.
    assert np.linalg.norm(p[-1] - p[0]) < 2 * np.linalg.norm(p[1] - p[0])
    # Point symmetric about the centre (the two lobes).
    flipped = -p
    d = np.linalg.norm(p[:, None, :] - flipped[None, :, :], axis=2).min(axis=1)
    assert d.max() < 1e-9


def test_circle() -> None:
    traj = circle((1.0, -1.0), 0.5, 2.0, 50.0)
    p = traj.points_base
    assert len(traj) == 100
    np.testing.assert_allclose(np.hypot(p[:, 0] - 1.0, p[:, 1] + 1.0), 0.5)
    steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
    np.testing.assert_allclose(steps, steps[0])  # constant speed
    np.testing.assert_allclose(p[0], [1.5, -1.0, 0.0])


def test_polyline_constant_speed() -> None:
    traj = polyline([(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)], speed_mps=0.5, rate_hz=50.0)
    p = traj.points_base
    np.testing.assert_allclose(p[0], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(p[-1], [1.0, 1.0, 0.0])
    assert len(traj) == 201  # 2 m at 1 cm per tick, plus the start
    on_legs = (np.abs(p[:, 1]) < 1e-12) | (np.abs(p[:, 0] - 1.0) < 1e-12)
    assert on_legs.all()


@pytest.mark.parametrize(
    "call",
    [
        lambda: infinity(size_m=0.0),
        lambda: infinity(duration_s=0.0),
        lambda: infinity(duration_s=0.01, rate_hz=50.0),
        lambda: circle((0, 0), -1.0, 1.0),
        lambda: polyline([(0, 0), (1, 0)], speed_mps=0.0),
        lambda: resample_constant_speed(np.zeros((1, 2)), 0.1),
        lambda: resample_constant_speed(np.array([[0.0, 0.0], [1.0, 0.0]]), 0.0),
        lambda: resample_constant_speed(np.array([[0.0, 0.0], [math.nan, 0.0]]), 0.1),
    ],
)
def test_bad_arguments_refused(call: object) -> None:
    with pytest.raises(ValueError):
        call()  # type: ignore[operator]


points = st.lists(
    st.tuples(st.floats(-5, 5), st.floats(-5, 5)), min_size=2, max_size=30
).map(lambda v: np.array(v, dtype=np.float64))


def _walk(p: np.ndarray, spacing: float) -> list[np.ndarray]:
    """Oracle: walk the segments, dropping a point every ``spacing`` of travel.

    The path's end is appended when the last drop falls short of it.
    """
    out = [p[0]]
    travelled = 0.0  # arc length at the start of the current segment
    next_at = spacing  # arc length of the next drop
    for a, b in itertools.pairwise(p):
        seg = float(np.linalg.norm(b - a))
        while seg > 0.0 and next_at <= travelled + seg * (1 + 1e-12):
            out.append(a + (b - a) * min((next_at - travelled) / seg, 1.0))
            next_at += spacing
        travelled += seg
    if travelled - (next_at - spacing) > 1e-9 * max(travelled, 1.0):
        out.append(p[-1])
    return out


@settings(max_examples=80)
@given(points, st.floats(0.01, 1.0))
def test_resampling_spacing_is_constant_along_the_path(p: np.ndarray, spacing: float) -> None:
    out = resample_constant_speed(p, spacing)
    want = np.array(_walk(p, spacing))
    assert out.shape == want.shape
    np.testing.assert_allclose(out, want, atol=1e-7)
    # Consecutive points are never farther apart than the spacing (chord <= arc).
    if len(out) > 1:
        assert np.linalg.norm(np.diff(out, axis=0), axis=1).max() <= spacing * (1 + 1e-9)


def test_resampling_a_straight_line_gives_exact_spacing() -> None:
    out = resample_constant_speed(np.array([[0.0, 0.0], [0.3, 0.4], [0.6, 0.8]]), 0.1)
    np.testing.assert_allclose(np.linalg.norm(np.diff(out, axis=0), axis=1), 0.1)
    assert len(out) == 11


def test_resampling_the_infinity_gives_constant_speed() -> None:
    p = infinity((1.5, 0.0), 1.0, 20.0, 500.0).points_base  # 10,000 points: near-exact arc
    out = resample_constant_speed(p, 0.02)
    chords = np.linalg.norm(np.diff(out[:-1], axis=0), axis=1)
    np.testing.assert_allclose(chords, 0.02, rtol=2e-3)  # chord vs arc on a curved path


def test_resampling_ignores_repeated_points() -> None:
    p = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [1.0, 0.0]])
    out = resample_constant_speed(p, 0.25)
    np.testing.assert_allclose(out[:, 0], [0.0, 0.25, 0.5, 0.75, 1.0])
