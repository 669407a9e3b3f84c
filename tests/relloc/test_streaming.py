"""Streaming relloc: converges, warm updates, never usable where the batch rules reject."""

from __future__ import annotations

import math

import numpy as np
import pytest

from laserturret.config.relloc import RellocConfig
from laserturret.relloc import solver as solver_module
from laserturret.relloc.participant import ParticipantParams, default_dot_path, simulate_run
from laserturret.relloc.solver import RellocReason, refine_relloc, solve_relloc
from laserturret.relloc.streaming import StreamingEstimate, StreamingRelloc, path_flatness

SETTINGS = RellocConfig()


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
    ests = stream(1, ParticipantParams(lag_s=0.0), window_s=2.0)
    warm = [e for e in ests if not e.cold]
    assert len(warm) >= len(ests) - 3  # a batch solve again only after a run of failures
    assert all(e.result.iterations <= 1 for e in warm)
    assert max(e.result.n_pairs for e in ests) == 101  # the 2 s window slides (50 Hz)


def test_a_growing_window_keeps_the_whole_session_thinned_evenly() -> None:
    # 12 s of pairs at 50 Hz (600) into a window of at most 120: every second, then
    # every fourth, then every eighth pair is kept.
    run = simulate_run(2, params=ParticipantParams(lag_s=0.0),
                       dot_path=default_dot_path(duration_s=12.0))
    p = run.pairs
    sr = StreamingRelloc(SETTINGS, max_pairs=120)
    fitted = []
    prev: StreamingEstimate | None = None
    for i in range(len(p)):
        est = sr.push(float(p.t_s[i]), p.origins[i], p.directions[i], p.dots[i])
        assert len(sr) <= 120
        if est is None:
            continue
        if est.fitted:
            fitted.append(i)
        else:  # thinned away: the previous estimate, unchanged
            assert prev is not None and est.pose == prev.pose and est.result is prev.result
        prev = est
    assert len(p) >= 590 and est is not None
    # The stored pairs span the whole session, evenly: the first pair is never dropped
    # and the kept pushes are spaced 8 apart at the end.
    assert est.result.n_pairs == len(sr) and 60 <= len(sr) <= 120
    assert np.diff(fitted[-10:]).tolist() == [8] * 9
    assert est.usable and est.pose is not None
    truth = run.true_pose
    assert math.hypot(est.pose.tx - truth.tx, est.pose.ty - truth.ty) < 0.3


@pytest.mark.parametrize(("seed", "lag_s"), [(0, 2.5), (1, 2.5), (2, 3.0)])
def test_never_usable_where_the_batch_rules_reject(seed: int, lag_s: float) -> None:
    run = simulate_run(seed, params=ParticipantParams(lag_s=lag_s))
    p = run.pairs
    assert not solve_relloc(p.origins, p.directions, p.dots, p.t_s, settings=SETTINGS,
                            fix_z_m=0.0).accepted
    ests = stream(seed, ParticipantParams(lag_s=lag_s))
    assert not any(e.usable for e in ests)


@pytest.mark.parametrize("window_s", [5.0, None])
def test_usable_implies_accepted_by_the_batch_checks_on_the_same_window(
    window_s: float | None,
) -> None:
    run = simulate_run(5, params=ParticipantParams(lag_s=0.0, noise_deg=3.0))
    p = run.pairs
    sr = StreamingRelloc(SETTINGS, window_s=window_s)
    checked = 0
    for i in range(len(p)):
        est = sr.push(float(p.t_s[i]), p.origins[i], p.directions[i], p.dots[i])
        if est is None or not est.usable or i % 5:
            continue
        # Sliding: the last 5 s; growing: everything so far (the estimator's thinned
        # window is a subset of it).
        lo = 0 if window_s is None else int(np.searchsorted(p.t_s, p.t_s[i] - 5.0))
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
    with pytest.raises(ValueError, match="max_pairs"):
        StreamingRelloc(SETTINGS, max_pairs=SETTINGS.min_pairs)
    with pytest.raises(ValueError, match="capacity"):
        StreamingRelloc(RellocConfig(min_pairs=100), capacity=50)


def test_a_straight_segment_has_no_flatness_the_infinity_shape_has() -> None:
    line = np.column_stack((np.linspace(0, 1, 50), np.linspace(0, 2, 50), np.zeros(50)))
    assert path_flatness(line) == pytest.approx(0.0, abs=1e-9)
    _, dots = default_dot_path()
    assert path_flatness(dots) == pytest.approx(0.41, abs=0.01)


@pytest.mark.parametrize("seed", range(5))
def test_flatness_is_the_ratio_of_the_dots_singular_values(seed: int) -> None:
    rng = np.random.default_rng(seed)
    dots = rng.normal(size=(50, 3)) * rng.uniform(0.1, 3.0, size=3) + rng.normal(size=3)
    sv = np.linalg.svd(dots - dots.mean(axis=0), compute_uv=False)
    assert path_flatness(dots) == pytest.approx(sv[1] / sv[0], rel=1e-9)


def test_the_origin_height_is_carried_through_the_warm_updates() -> None:
    # A dot climbing and sinking (targets at several heights) and a person whose rays
    # start 0.2 m above the model's eyes: every estimate of the stream carries the
    # height, the last one near the truth; switched off, none does.
    t, dots = default_dot_path(duration_s=8.0)
    dots = dots.copy()
    dots[:, 2] = 0.8 + 0.6 * np.sin(2.0 * math.pi * 1.5 * t / 5.0)
    params = ParticipantParams(noise_deg=0.5, bias_deg=0.0, origin_sd_m=0.0, origin_dz_m=0.2)
    run = simulate_run(6, params=params, dot_path=(t, dots))
    p = run.pairs
    model_h = float(p.origins[:, 2].mean())
    on, off = StreamingRelloc(SETTINGS), StreamingRelloc(SETTINGS, estimate_origin_height=False)
    last_on = last_off = None
    for i in range(len(p)):
        args = (float(p.t_s[i]), p.origins[i], p.directions[i], p.dots[i])
        last_on = on.push(*args) or last_on
        last_off = off.push(*args) or last_off
        if last_on is not None:
            assert math.isfinite(last_on.result.sigma_origin_height_m)
    assert last_on is not None and last_off is not None
    assert last_on.result.origin_height_m == pytest.approx(model_h + 0.2, abs=0.05)
    assert last_off.result.origin_height_m == pytest.approx(model_h)
    assert math.isnan(last_off.result.sigma_origin_height_m)


@pytest.mark.parametrize("window_s", [1.0, None])
def test_the_window_is_the_pushed_pairs_prepared(window_s: float | None) -> None:
    # The estimator keeps its window in the solver's layout, filled one pair at a time
    # (each ray's frame computed when pushed); through compaction (sliding, a small
    # capacity) and thinning (growing, a small max_pairs) it stays what prepare_pairs
    # makes of the same pairs.
    run = simulate_run(3, params=ParticipantParams(lag_s=0.0))
    p = run.pairs
    # min_pairs 50 (the default): a capacity of 128 compacts a 1 s window (50 pairs)
    # often; max_pairs 100 thins a 5 s run twice.
    sr = StreamingRelloc(SETTINGS, window_s=window_s, capacity=128, max_pairs=100)
    kept: list[int] = []
    for i in range(len(p)):
        before = len(sr)
        sr.push(float(p.t_s[i]), p.origins[i], 3.0 * p.directions[i], p.dots[i])
        if window_s is None:
            if len(sr) < before:  # thinned: every second pair kept
                kept = kept[::2]
            if len(sr) > len(kept):
                kept.append(i)
        else:
            kept.append(i)
            kept = [k for k in kept if p.t_s[k] >= p.t_s[i] - window_s][-128:]
        assert len(sr) == len(kept)
        if i % 17 == 0 or i == len(p) - 1:
            want = solver_module.prepare_pairs(p.origins[kept], p.directions[kept],
                                               p.dots[kept], p.t_s[kept])
            got = sr.window
            np.testing.assert_allclose(got.cols, want.cols, atol=1e-12)
            assert got.t_s is not None and want.t_s is not None
            np.testing.assert_array_equal(got.t_s, want.t_s)
