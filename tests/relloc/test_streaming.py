"""Streaming relloc: converges, warm updates, never usable where the batch rules reject."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from laserturret.config.relloc import RellocConfig
from laserturret.relloc.participant import ParticipantParams, default_dot_path, simulate_run
from laserturret.relloc.solver import RellocReason, refine_relloc, solve_relloc
from laserturret.relloc.streaming import StreamingEstimate, StreamingRelloc, path_flatness
from laserturret.runtime.compose import build_solver_settings

SETTINGS = build_solver_settings(RellocConfig())


def stream(seed: int, params: ParticipantParams, **kw: object) -> list[StreamingEstimate]:
    run = simulate_run(seed, params=params)
    p = run.pairs
    sr = StreamingRelloc(SETTINGS, **kw)  # type: ignore[arg-type]
    out = []
    for i in range(len(p)):
        est = sr.push(float(p.t_s[i]), p.origins[i], p.directions[i], p.dots[i])
        if est is not None:
            out.append(est)
    return out


@pytest.mark.parametrize("seed", [0, 3, 4])
def test_the_estimate_converges_and_becomes_usable(seed: int) -> None:
    run = simulate_run(seed, params=ParticipantParams(lag_s=0.0))
    ests = stream(seed, ParticipantParams(lag_s=0.0))
    assert ests[0].cold and not any(e.cold for e in ests[1:])  # one batch solve, then warm
    assert len(run.pairs) - len(ests) == SETTINGS.min_pairs - 1
    last = ests[-1]
    assert last.usable and last.pose is not None
    truth = run.true_pose
    assert math.hypot(last.pose.tx - truth.tx, last.pose.ty - truth.ty) < 0.3
    first = next(e for e in ests if e.usable)
    assert first.t_s - float(run.pairs.t_s[0]) >= 3.0  # usable_min_s


def test_warm_updates_are_a_couple_of_iterations() -> None:
    ests = stream(1, ParticipantParams(lag_s=0.0))
    warm = [e for e in ests if not e.cold]
    assert len(warm) >= len(ests) - 3  # a batch solve again only after a run of failures
    assert all(e.result.iterations <= 1 for e in warm)
    assert max(e.result.n_pairs for e in ests) <= 251  # the 5 s window slides


@pytest.mark.parametrize(("seed", "lag_s"), [(0, 2.5), (1, 2.5), (2, 3.0)])
def test_never_usable_where_the_batch_rules_reject(seed: int, lag_s: float) -> None:
    run = simulate_run(seed, params=ParticipantParams(lag_s=lag_s))
    p = run.pairs
    assert not solve_relloc(p.origins, p.directions, p.dots, p.t_s, settings=SETTINGS,
                            fix_z_m=0.0).accepted
    ests = stream(seed, ParticipantParams(lag_s=lag_s))
    assert not any(e.usable for e in ests)


def test_usable_implies_accepted_by_the_batch_checks_on_the_same_window() -> None:
    run = simulate_run(5, params=ParticipantParams(lag_s=0.0, noise_deg=3.0))
    p = run.pairs
    sr = StreamingRelloc(SETTINGS)
    checked = 0
    for i in range(len(p)):
        est = sr.push(float(p.t_s[i]), p.origins[i], p.directions[i], p.dots[i])
        if est is None or not est.usable or i % 10:
            continue
        lo = int(np.searchsorted(p.t_s, p.t_s[i] - 5.0))
        # The same pose, re-checked from scratch on the same window: still accepted.
        again = refine_relloc(p.origins[lo:i + 1], p.directions[lo:i + 1], p.dots[lo:i + 1],
                              p.t_s[lo:i + 1], est.result, settings=SETTINGS, fix_z_m=0.0,
                              max_iterations=0)
        assert again.accepted and again.reason is RellocReason.ACCEPTED
        checked += 1
    assert checked >= 3


def test_refused_pairs_and_reset() -> None:
    sr = StreamingRelloc(SETTINGS)
    assert sr.push(0.0, (0, 0, 1.7), (1, 0, 0), (math.nan, 0, 0)) is None
    assert sr.push(0.0, (0, 0, 1.7), (0, 0, 0), (1, 0, 0)) is None
    assert len(sr) == 0
    sr.push(1.0, (0, 0, 1.7), (1, 0, -0.5), (1, 0, 0))
    assert sr.push(0.5, (0, 0, 1.7), (1, 0, -0.5), (1, 0, 0)) is None  # time went back
    assert len(sr) == 1
    sr.reset()
    assert len(sr) == 0
    with pytest.raises(ValueError, match="window_s"):
        StreamingRelloc(SETTINGS, window_s=0.0)
    with pytest.raises(ValueError, match="capacity"):
        StreamingRelloc(replace(SETTINGS, min_pairs=100), capacity=50)


def test_a_straight_segment_has_no_flatness_the_infinity_shape_has() -> None:
    line = np.column_stack((np.linspace(0, 1, 50), np.linspace(0, 2, 50), np.zeros(50)))
    assert path_flatness(line) == pytest.approx(0.0, abs=1e-9)
    _, dots = default_dot_path()
    assert path_flatness(dots) == pytest.approx(0.41, abs=0.01)
