"""Report numbers: distances to targets, curves over trials, the relloc error table."""

from __future__ import annotations

import math

import numpy as np
import pytest

from laserturret.report.analysis import (
    distance_curve,
    feedback_summary,
    final_distance_m,
    relloc_errors,
)
from laserturret.report.trials import PointingTrial, RellocTrial


def _trial(points: list[list[float]], feedback: bool = False) -> PointingTrial:
    pts = np.array(points, dtype=np.float64)
    return PointingTrial(1, 0, 0, feedback, np.array([2.0, 0.0]), np.arange(len(pts)) * 0.02, pts)


def test_final_distance_is_the_last_valid_sample() -> None:
    t = _trial([[0.0, 0.0], [2.0, 0.5], [math.nan, math.nan]])
    assert final_distance_m(t) == pytest.approx(0.5)
    assert math.isnan(final_distance_m(_trial([[math.nan, math.nan]])))


def test_curve_ignores_missing_samples() -> None:
    a = _trial([[2.0, 1.0], [2.0, 1.0], [2.0, 0.0]])
    b = _trial([[2.0, 3.0], [math.nan, math.nan], [2.0, 0.0]])
    c = distance_curve([a, b])
    np.testing.assert_allclose(c.mean_m, [2.0, 1.0, 0.0])
    np.testing.assert_allclose(c.n, [2, 1, 2])
    np.testing.assert_allclose(c.q25_m, [1.5, 1.0, 0.0])
    np.testing.assert_allclose(c.t_s, [0.0, 0.02, 0.04])


def test_summary_median_and_hold_phase() -> None:
    trials = [_trial([[0.0, 0.0], [2.0, d]]) for d in (0.1, 0.2, 0.9)]
    s = feedback_summary(trials)
    assert s.n_trials == 3
    assert s.median_final_distance_m == pytest.approx(0.2)
    assert s.mean_hold_distance_m == pytest.approx(0.4)  # second half: the last sample


def test_relloc_table_as_in_the_thesis() -> None:
    def rt(true: tuple[float, float], est: tuple[float, float] | None, accepted: bool = True,
           yaw: float | None = 2.0, res: float | None = 1.0) -> RellocTrial:
        return RellocTrial(1, 0, np.array(true), None if est is None else np.array(est), yaw,
                           res, accepted, "accepted" if accepted else "residual")

    e = relloc_errors([
        rt((1.0, 1.0), (1.3, 1.4)),  # 0.5 m: dx 0.3, dy 0.4
        rt((2.0, 0.0), (1.9, 0.0), accepted=False, yaw=-4.0, res=6.0),  # 0.1 m
        rt((0.0, 2.0), None, accepted=False, yaw=None, res=None),
    ])
    assert (e.n_trials, e.n_accepted, e.n_estimated) == (3, 1, 2)
    assert e.mean_distance_m == pytest.approx(0.3)
    assert e.mean_abs_x_m == pytest.approx(0.2)
    assert e.mean_abs_y_m == pytest.approx(0.2)
    assert e.mean_abs_yaw_deg == pytest.approx(3.0)
    assert e.median_residual_deg == pytest.approx(3.5)


def test_relloc_table_without_estimates_is_nan() -> None:
    e = relloc_errors([RellocTrial(1, 0, np.zeros(2), None, None, None, False, "too_few_pairs")])
    assert math.isnan(e.mean_distance_m) and math.isnan(e.median_residual_deg)
