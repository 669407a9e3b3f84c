"""Ray-plane intersection: hits in front, none when parallel or behind."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from laserturret.geometry.planes import FLOOR, Plane, intersect_ray_plane, ray_plane_parameter

coord = st.floats(-10, 10, allow_nan=False)


def test_floor_hit_straight_down() -> None:
    hit = intersect_ray_plane(np.array([1.0, 2.0, 1.5]), np.array([0.0, 0.0, -2.0]), FLOOR)
    assert hit is not None
    np.testing.assert_allclose(hit, [1.0, 2.0, 0.0])


def test_parallel_ray_has_no_hit() -> None:
    assert intersect_ray_plane(np.array([0, 0, 1.0]), np.array([1.0, 0, 0]), FLOOR) is None


def test_plane_behind_origin_has_no_hit() -> None:
    assert intersect_ray_plane(np.array([0, 0, 1.0]), np.array([1.0, 0, 0.1]), FLOOR) is None


def test_zero_normal_refused() -> None:
    with pytest.raises(ValueError, match="normal"):
        Plane.make((0, 0, 0), (0, 0, 0))


@given(coord, coord, st.floats(0.1, 5), coord, coord, st.floats(-5, -0.05))
def test_hit_lies_on_plane_and_on_ray(
    x: float, y: float, z: float, dx: float, dy: float, dz: float
) -> None:
    wall = Plane.make((3.0, 0.0, 0.0), (-1.0, 0.2, 0.0))
    for plane in (FLOOR, wall):
        o = np.array([x, y, z])
        d = np.array([dx, dy, dz])
        s = float(ray_plane_parameter(o, d, plane))
        if not np.isfinite(s) or s <= 0:
            assert intersect_ray_plane(o, d, plane) is None
            continue
        hit = intersect_ray_plane(o, d, plane)
        assert hit is not None
        assert abs((hit - np.array(plane.point)) @ np.array(plane.normal)) < 1e-9 * (1 + s)
        np.testing.assert_allclose(hit, o + s * d)


def test_batch_matches_single() -> None:
    rng = np.random.default_rng(1)
    o = rng.normal(size=(50, 3)) + [0, 0, 2]
    d = rng.normal(size=(50, 3))
    d[0] = [1.0, 0.0, 0.0]
    s = ray_plane_parameter(o, d, FLOOR)
    assert np.isnan(s[0])
    for i in range(1, 50):
        assert s[i] == pytest.approx(float(ray_plane_parameter(o[i], d[i], FLOOR)))
