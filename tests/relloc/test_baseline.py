"""The published method: exact pairs near the zero pose are recovered; its threshold."""

from __future__ import annotations

import numpy as np

from laserturret.geometry.frames import Pose4
from laserturret.relloc.baseline import solve_published
from laserturret.relloc.participant import default_dot_path


def test_exact_pairs_are_recovered_from_the_zero_start() -> None:
    truth = Pose4(0.6, -0.4, 0.1, 0.3)
    _, dots = default_dot_path()
    eye = np.array([0.0, 0.0, 1.7])
    d = truth.apply(dots) - eye
    res = solve_published(np.broadcast_to(eye, d.shape), d * 2.5, dots)
    assert res.accepted and res.residual_deg < 0.01
    assert np.allclose(res.pose.as_array(), truth.as_array(), atol=2e-3)
    assert res.solve_ms > 0.0


def test_a_residual_of_10_degrees_or_more_is_not_accepted() -> None:
    _, dots = default_dot_path()
    rng = np.random.default_rng(0)
    eye = np.array([0.0, 0.0, 1.7])
    d = rng.normal(size=dots.shape)  # rays unrelated to the dots
    res = solve_published(np.broadcast_to(eye, d.shape), d, dots)
    assert res.residual_deg >= 10.0 and not res.accepted
    assert -np.pi <= res.pose.yaw < np.pi  # wrapped
