"""The relloc solver: exact recovery, lag, robustness, quality and rejection reasons."""

from __future__ import annotations

import asyncio
import math
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from laserturret.config import load_settings
from laserturret.config.relloc import RellocConfig
from laserturret.errors import RellocError
from laserturret.geometry.frames import Pose4, wrap_angle
from laserturret.relloc import solver as solver_module
from laserturret.relloc.participant import (
    ParticipantParams,
    SimulatedRun,
    default_dot_path,
    simulate_run,
)
from laserturret.relloc.solver import RellocReason, RellocResult
from laserturret.relloc.solver import refine_relloc as _refine
from laserturret.relloc.solver import solve_relloc as _solve_relloc
from laserturret.relloc.solver import submit_solve as _submit_solve
from laserturret.runtime.compose import build_models

EYE = np.array([0.0, 0.0, 1.7])
SETTINGS = RellocConfig()


def solve_relloc(*args: object, settings: RellocConfig = SETTINGS, **kw: object) -> RellocResult:
    """The solver with the default ``[relloc]`` settings unless a test gives others."""
    return _solve_relloc(*args, settings=settings, **kw)  # type: ignore[arg-type]


def submit_solve(
    *args: object, settings: RellocConfig = SETTINGS, **kw: object
) -> asyncio.Future[RellocResult]:
    """The executor solve with the default ``[relloc]`` settings."""
    return _submit_solve(*args, settings=settings, **kw)  # type: ignore[arg-type]


def pose_from_stand(distance_m: float, bearing: float, heading: float) -> Pose4:
    """The pose of base_frame in human_footprint for a user standing ``distance_m``
    from the path centre (1.5, 0) at ``bearing``, facing ``heading`` (base_frame)."""
    user = Pose4(1.5 + distance_m * math.cos(bearing), distance_m * math.sin(bearing), 0.0, heading)
    return user.inverse()


def exact_pairs(
    pose: Pose4, lag_s: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Noise-free pairs: rays from the eye through the dot ``lag_s`` earlier."""
    t, dots = default_dot_path()
    _, earlier = default_dot_path()
    if lag_s:
        earlier = np.column_stack([np.interp(t - lag_s, t, dots[:, i]) for i in range(3)])
    d = pose.apply(earlier) - EYE
    return np.broadcast_to(EYE, d.shape).copy(), d * 3.7, dots, t


def pos_error(result: RellocResult, truth: Pose4) -> float:
    assert result.pose is not None
    return math.hypot(result.pose.tx - truth.tx, result.pose.ty - truth.ty)


def solve_run(run: SimulatedRun, **kw: object) -> RellocResult:
    p = run.pairs
    return solve_relloc(p.origins, p.directions, p.dots, p.t_s, **kw)  # type: ignore[arg-type]


@settings(max_examples=25, deadline=None)
@given(
    distance=st.floats(2.0, 4.0),
    bearing=st.floats(-math.pi, math.pi),
    heading=st.floats(-math.pi, math.pi),
)
def test_exact_recovery_any_pose_any_yaw(distance: float, bearing: float, heading: float) -> None:
    truth = pose_from_stand(distance, bearing, heading)
    o, d, p, t = exact_pairs(truth)
    r = solve_relloc(o, d, p, t)
    assert r.accepted and r.reason is RellocReason.ACCEPTED
    assert r.pose is not None
    assert np.allclose(r.pose.as_array()[:3], truth.as_array()[:3], atol=1e-6)
    assert abs(wrap_angle(r.pose.yaw - truth.yaw)) < 1e-6
    assert r.residual_deg < 1e-5
    assert abs(r.lag_s) < 1e-9
    assert r.n_pairs == len(t) and r.n_rejected == 0 and r.n_outliers == 0


@pytest.mark.parametrize("yaw_deg", range(-180, 180, 45))
def test_exact_recovery_through_the_participant_chain(yaw_deg: int) -> None:
    truth = pose_from_stand(3.0, math.radians(yaw_deg + 20), math.radians(yaw_deg))
    quiet = ParticipantParams(lag_s=0.0, noise_deg=0.0, bias_deg=0.0, origin_sd_m=0.0)
    run = simulate_run(yaw_deg + 180, params=quiet, pose=truth)
    r = solve_run(run)
    assert r.accepted
    assert pos_error(r, truth) < 1e-4
    assert r.pose is not None and abs(wrap_angle(r.pose.yaw - truth.yaw)) < 1e-4


def test_fixed_z_is_held_and_still_exact() -> None:
    truth = pose_from_stand(2.5, 1.0, -2.0)
    o, d, p, t = exact_pairs(truth)
    r = solve_relloc(o, d, p, t, fix_z_m=0.0)
    assert r.pose is not None and r.pose.tz == 0.0
    assert pos_error(r, truth) < 1e-6


def test_the_daemon_solves_with_the_relloc_section_as_configured(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # One settings type: what [relloc] (here from the environment) says is what the
    # solver reads, with no copy in between that could drop or default a key.
    monkeypatch.setenv("LASERTURRET_RELLOC__MIN_PAIRS", "100000")
    settings = load_settings(None)
    solver = build_models(settings).solver
    assert solver is settings.relloc
    o, d, p, t = exact_pairs(pose_from_stand(3.0, 0.5, 2.0))
    assert _solve_relloc(o, d, p, t, settings=solver).reason is RellocReason.TOO_FEW_PAIRS


def test_known_lag_is_recovered_exactly_without_noise() -> None:
    truth = pose_from_stand(3.0, 0.5, 2.5)
    o, d, p, t = exact_pairs(truth, lag_s=0.25)
    r = solve_relloc(o, d, p, t)
    assert r.lag_s == pytest.approx(0.25, abs=2e-3)
    assert pos_error(r, truth) < 5e-3
    no_lag = solve_relloc(o, d, p, t, estimate_lag=False)
    assert pos_error(no_lag, truth) > 5 * pos_error(r, truth)


@pytest.mark.parametrize("lag_s", [0.25, -0.15])
def test_lag_recovered_from_noisy_participant(lag_s: float) -> None:
    errors, blind = [], []
    for seed in range(6):
        run = simulate_run(seed, params=ParticipantParams(lag_s=lag_s, noise_deg=2.0,
                                                          bias_period_s=6.0))
        r = solve_run(run)
        assert r.lag_s == pytest.approx(lag_s, abs=0.05)
        errors.append(pos_error(r, run.true_pose))
        blind.append(pos_error(solve_run(run, estimate_lag=False), run.true_pose))
    # Trailing by 0.25 s costs a lot; leading by 0.15 s less, but never hurts. (Both
    # fits estimate the pitch offset, which absorbs a little of a lag's effect.)
    assert np.median(errors) < (0.7 if lag_s > 0 else 1.0) * np.median(blind)


def test_pairing_at_the_known_lag_leaves_no_lag_to_find() -> None:
    params = ParticipantParams(lag_s=0.25, noise_deg=0.0, bias_deg=0.0, origin_sd_m=0.0)
    run = simulate_run(11, params=params, pair_lag_s=0.25)
    r = solve_run(run)
    assert abs(r.lag_s) < 1e-3 and pos_error(r, run.true_pose) < 1e-3
    assert r.residual_deg < 0.01


def test_lag_zero_estimates_zero_and_pose_no_worse() -> None:
    errors, blind, lags = [], [], []
    for seed in range(8):
        run = simulate_run(seed, params=ParticipantParams(lag_s=0.0, noise_deg=2.0))
        r = solve_run(run)
        lags.append(r.lag_s)
        errors.append(pos_error(r, run.true_pose))
        blind.append(pos_error(solve_run(run, estimate_lag=False), run.true_pose))
    assert max(abs(v) for v in lags) < 0.05
    assert sum(v == 0.0 for v in lags) >= 6  # the F-test keeps lag 0 most of the time
    assert np.median(errors) <= np.median(blind) * 1.02


def test_a_lag_chosen_by_the_residual_alone_overfits_the_f_test_keeps_zero(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """True lag 0 and a slowly drifting bias (which a lag can partly mimic)."""
    runs = [simulate_run(seed, params=ParticipantParams(lag_s=0.0, noise_deg=2.0, bias_deg=3.0,
                                                        bias_period_s=6.0))
            for seed in range(12)]
    tested = [solve_run(run) for run in runs]
    monkeypatch.setattr(  # keep the lag whenever it lowers the mean angle at all
        solver_module, "_significant",
        lambda fit0, fit1, alpha, eff: float(fit1.angles.mean()) < float(fit0.angles.mean()),
    )
    monkeypatch.setattr(solver_module, "_holds_on_halves", lambda *args: True)
    greedy = [solve_run(run) for run in runs]
    assert sum(r.lag_s != 0.0 for r in greedy) >= 10
    assert all(g.residual_deg <= t.residual_deg for g, t in zip(greedy, tested, strict=True))
    assert sum(r.lag_s != 0.0 for r in tested) <= 2
    # The smaller residual bought nothing: the pose is no better.
    truths = [run.true_pose for run in runs]
    tested_err = np.median([pos_error(r, p) for r, p in zip(tested, truths, strict=True)])
    greedy_err = np.median([pos_error(r, p) for r, p in zip(greedy, truths, strict=True)])
    assert tested_err <= greedy_err * 1.02


def test_a_dot_path_too_short_to_shift_leaves_the_lag_out() -> None:
    truth = pose_from_stand(3.0, 0.5, 2.5)
    o, d, p, t = exact_pairs(truth)
    r = solve_relloc(o, d, p, t, dot_path=(t[:1], p[:1]))
    assert r.accepted and r.lag_s == 0.0 and pos_error(r, truth) < 1e-6


def test_robust_loss_resists_glances() -> None:
    params = ParticipantParams(lag_s=0.0, noise_deg=2.0, glance_fraction=0.15)
    robust, plain = [], []
    for seed in range(5):
        run = simulate_run(seed, params=params)
        assert run.glancing.any()
        robust.append(pos_error(solve_run(run), run.true_pose))
        lin = solve_run(run, settings=RellocConfig(loss="linear"))
        plain.append(pos_error(lin, run.true_pose))
    assert np.median(robust) < 0.7 * np.median(plain)


def test_quality_fields_are_consistent() -> None:
    run = simulate_run(3, params=ParticipantParams(lag_s=0.0, noise_deg=2.0, bias_deg=0.0,
                                                   origin_sd_m=0.0,
                                                   glance_fraction=0.1))
    r = solve_run(run)
    assert r.accepted
    assert 0.5 < r.residual_deg < 10.0
    assert 0.0 < r.sigma_tx_m < 0.2 and 0.0 < r.sigma_ty_m < 0.2 and 0.0 < r.sigma_yaw_rad < 0.1
    assert r.n_outliers >= int(0.5 * run.glancing.sum())
    assert r.span_deg > RellocConfig().min_span_deg
    assert r.solve_ms > 0.0 and r.iterations > 0
    # The estimate is within a few sigma of the truth (white noise only).
    assert abs(r.pose.tx - run.true_pose.tx) < 6 * r.sigma_tx_m + 0.02  # type: ignore[union-attr]


def test_too_few_pairs() -> None:
    o, d, p, t = exact_pairs(pose_from_stand(3.0, 0.0, 0.0))
    r = solve_relloc(o[:49], d[:49], p[:49], t[:49])
    assert r.reason is RellocReason.TOO_FEW_PAIRS and not r.accepted and r.pose is None
    assert r.n_pairs == 49


def test_nan_rows_skipped_and_counted_and_can_leave_too_few() -> None:
    o, d, p, t = exact_pairs(pose_from_stand(3.0, 0.0, 0.0))
    d[::3] = np.nan
    p[1, 0] = np.inf
    r = solve_relloc(o, d, p, t)
    assert r.n_rejected == len(range(0, len(t), 3)) + 1
    assert r.n_pairs == len(t) - r.n_rejected and r.accepted
    d[: len(t) - 40] = 0.0  # zero directions are unusable too
    r = solve_relloc(o, d, p, t)
    assert r.reason is RellocReason.TOO_FEW_PAIRS


def test_residual_above_threshold() -> None:
    run = simulate_run(1, params=ParticipantParams(lag_s=0.0, noise_deg=30.0))
    r = solve_run(run)
    assert r.reason is RellocReason.RESIDUAL_TOO_HIGH and not r.accepted
    assert r.residual_deg >= 10.0 and r.pose is not None


def test_degenerate_geometry_when_the_dot_stands_still() -> None:
    truth = pose_from_stand(3.0, 0.3, 1.0)
    t = np.arange(250) / 50.0
    dots = np.tile([1.5, 0.0, 0.0], (250, 1)) + np.random.default_rng(0).normal(0, 0.01, (250, 3))
    d = truth.apply(dots) - EYE
    r = solve_relloc(np.tile(EYE, (250, 1)), d, dots, t)
    assert r.reason is RellocReason.DEGENERATE_GEOMETRY and not r.accepted


def test_bad_shapes_raise() -> None:
    with pytest.raises(RellocError, match="shape"):
        solve_relloc(np.zeros((5, 2)), np.zeros((5, 3)), np.zeros((5, 3)))
    with pytest.raises(RellocError, match="length"):
        solve_relloc(np.zeros((5, 3)), np.zeros((4, 3)), np.zeros((5, 3)))
    with pytest.raises(RellocError, match="t_s"):
        solve_relloc(np.zeros((5, 3)), np.zeros((5, 3)), np.zeros((5, 3)), np.zeros(3))


async def test_loop_ticks_while_the_solve_is_running(monkeypatch: pytest.MonkeyPatch) -> None:
    truth = pose_from_stand(3.0, 0.0, 1.0)
    o, d, p, t = exact_pairs(truth)
    inside, gate = threading.Event(), threading.Event()
    real = solver_module._grid_starts

    def held(*args: object) -> object:
        inside.set()
        gate.wait(timeout=30.0)
        return real(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(solver_module, "_grid_starts", held)
    with ThreadPoolExecutor(max_workers=1) as pool:
        fut = submit_solve(o, d, p, t, executor=pool)
        while not inside.is_set():
            await asyncio.sleep(0.001)
        for _ in range(5):  # the solve is mid-way in the worker; the loop keeps ticking
            await asyncio.sleep(0.001)
            assert not fut.done()
        gate.set()
        result = await asyncio.wait_for(fut, timeout=30.0)
    assert result.accepted and pos_error(result, truth) < 1e-6


async def test_submit_solve_keeps_the_loop_ticking(monkeypatch: pytest.MonkeyPatch) -> None:
    truth = pose_from_stand(3.0, 0.0, 1.0)
    o, d, p, t = exact_pairs(truth)
    ticked = threading.Event()
    real_solve = solver_module.solve_relloc

    def solve_once_the_loop_ticked(*args: Any, **kwargs: Any) -> RellocResult:
        # The solve itself waits until the loop has ticked 5 times meanwhile: a solve
        # run on the loop thread could never see that (and fails here, not hangs).
        if not ticked.wait(timeout=30.0):
            raise AssertionError("the event loop did not tick while the solve ran")
        return real_solve(*args, **kwargs)

    monkeypatch.setattr(solver_module, "solve_relloc", solve_once_the_loop_ticked)
    with ThreadPoolExecutor(max_workers=1) as pool:
        fut = submit_solve(o, d, p, t, executor=pool)
        o[:] = np.nan  # the caller may reuse its buffers: the solve got copies
        for _ in range(5):
            await asyncio.sleep(0.001)
        ticked.set()
        result = await asyncio.wait_for(fut, timeout=30.0)
    assert result.accepted and pos_error(result, truth) < 1e-6


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(50, 120), timed=st.booleans())
def test_garbage_pairs_give_a_rejection_not_an_exception(seed: int, n: int, timed: bool) -> None:
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0.0, 5.0, n)) if timed else None
    with np.errstate(all="raise"):
        r = solve_relloc(rng.normal(size=(n, 3)), rng.normal(size=(n, 3)),
                         3.0 * rng.normal(size=(n, 3)), t)
    assert r.pose is not None and np.isfinite(r.pose.as_array()).all()
    assert not r.accepted and r.reason in (RellocReason.RESIDUAL_TOO_HIGH,
                                           RellocReason.DEGENERATE_GEOMETRY)


def test_identical_dots_and_rays_are_degenerate() -> None:
    n = 60
    r = solve_relloc(np.tile(EYE, (n, 1)), np.tile([1.0, 0.0, -1.0], (n, 1)),
                     np.tile([1.5, 0.0, 0.0], (n, 1)), np.arange(n) / 50.0)
    assert r.reason is RellocReason.DEGENERATE_GEOMETRY


@pytest.mark.parametrize("seed", [0, 1, 3])
def test_a_lag_far_outside_its_range_is_rejected_not_accepted_metres_off(seed: int) -> None:
    """Issue 10: ``relloc simulate --seed 0 --lag 2.5`` then ``solve`` was accepted with
    the turret 3.9 m under the floor; tz free (as the CLI solves) and tz held. The
    parameters are the ones ``relloc simulate --lag 2.5`` uses."""
    run = simulate_run(seed, params=ParticipantParams(lag_s=2.5, noise_deg=2.0))
    free = solve_run(run)
    held = solve_run(run, fix_z_m=0.0)
    for r in (free, held):
        assert not r.accepted and r.detail
        assert r.reason in (RellocReason.IMPLAUSIBLE_POSE, RellocReason.AT_LIMIT,
                            RellocReason.DEGENERATE_GEOMETRY, RellocReason.TOO_UNCERTAIN)
    if seed == 0:
        assert free.reason is RellocReason.IMPLAUSIBLE_POSE and "below the floor" in free.detail


def test_each_plausibility_rule_names_its_reason() -> None:
    truth = pose_from_stand(3.0, 0.5, 2.5)
    o, d, p, t = exact_pairs(truth, lag_s=0.25)
    ok = solve_relloc(o, d, p, t, fix_z_m=0.0)
    assert ok.accepted and ok.detail == ""
    low = solve_relloc(o, d, p, t, fix_z_m=-1.5)
    assert low.reason is RellocReason.IMPLAUSIBLE_POSE and "below the floor" in low.detail
    near = RellocConfig(max_range_m=2.0)
    far = solve_relloc(o, d, p, t, fix_z_m=0.0, settings=near)
    assert far.reason is RellocReason.IMPLAUSIBLE_POSE and "pointing range" in far.detail
    short = RellocConfig(lag_max_s=0.15)
    trailing = simulate_run(1, params=ParticipantParams(lag_s=0.3, noise_deg=2.0,
                                                        bias_period_s=6.0))
    edge = solve_run(trailing, fix_z_m=0.0, settings=short)
    assert edge.reason is RellocReason.AT_LIMIT and "lag" in edge.detail
    strict = RellocConfig(max_sigma_m=1e-9)
    noisy = simulate_run(2, params=ParticipantParams(lag_s=0.0))
    vague = solve_run(noisy, fix_z_m=0.0, settings=strict)
    assert vague.reason is RellocReason.TOO_UNCERTAIN and "sigma" in vague.detail


def test_a_pitch_offset_is_recovered_with_tz_held_and_pinned_at_its_bound_rejected() -> None:
    truth = pose_from_stand(2.5, -0.7, 1.0)
    o, d, p, t = exact_pairs(truth)
    tilt = math.radians(-6.0)  # the arm points 6 deg above what the person looks at
    h = np.hypot(d[:, 0], d[:, 1])
    el = np.arctan2(d[:, 2], h) - tilt
    raised = np.column_stack((d[:, 0] / h * np.cos(el), d[:, 1] / h * np.cos(el), np.sin(el)))
    r = solve_relloc(o, raised, p, t, fix_z_m=0.0)
    assert r.accepted and math.degrees(r.pitch_offset_rad) == pytest.approx(-6.0, abs=0.01)
    assert pos_error(r, truth) < 1e-3
    narrow = solve_relloc(o, raised, p, t, fix_z_m=0.0,
                          settings=RellocConfig(pitch_offset_max_deg=3.0))
    assert narrow.reason is RellocReason.AT_LIMIT and "pitch" in narrow.detail
    off = solve_relloc(o, raised, p, t, fix_z_m=0.0,
                       settings=RellocConfig(pitch_offset_max_deg=0.0))
    assert off.pitch_offset_rad == 0.0 and pos_error(off, truth) > 0.1


def test_sigmas_cover_about_two_thirds_of_simulated_errors() -> None:
    """Errors within one sigma (tx and ty) over simulated runs: about 68 % if honest.
    The default participant's rays meet 0.1 m (SD) off its eyes, which the sigmas'
    body term covers; measured over 40 runs: 62 % (docs/relloc.md); the old
    independent-error sigmas covered far less."""
    z = []
    for seed in range(24):
        run = simulate_run(seed, params=ParticipantParams(lag_s=0.0))
        r = solve_run(run, fix_z_m=0.0)
        assert r.accepted and r.pose is not None
        z += [abs(r.pose.tx - run.true_pose.tx) / r.sigma_tx_m,
              abs(r.pose.ty - run.true_pose.ty) / r.sigma_ty_m]
    within = float(np.mean(np.asarray(z) < 1.0))
    assert 0.4 <= within <= 0.9


def test_no_number_of_pairs_shrinks_the_position_sigma_below_the_body_model() -> None:
    # One loop drawn over 200 s (10000 pairs), a slow 1 deg error: the fit's own sigma
    # shrinks with the pairs, where the person's rays really meet does not.
    params = ParticipantParams(lag_s=0.0, noise_deg=0.5, bias_deg=1.0, origin_sd_m=0.0)
    run = simulate_run(4, params=params, dot_path=default_dot_path(duration_s=200.0))
    assert len(run.pairs) > 9000
    for body in (0.1, 0.0):
        r = solve_run(run, fix_z_m=0.0, settings=RellocConfig(body_sigma_m=body),
                      estimate_lag=False)
        assert r.accepted
        if body:
            assert 0.1 <= min(r.sigma_tx_m, r.sigma_ty_m) < 0.11
        else:
            assert max(r.sigma_tx_m, r.sigma_ty_m) < 0.03


def test_refine_from_a_nearby_pose_converges_and_needs_a_pose() -> None:
    truth = pose_from_stand(3.0, -1.0, 0.4)
    o, d, p, t = exact_pairs(truth)
    start = solve_relloc(o, d, p, t, fix_z_m=0.0)
    assert start.pose is not None
    nudged = replace(start, pose=Pose4(start.pose.tx + 0.05, start.pose.ty - 0.05, 0.0,
                                       start.pose.yaw + 0.01))
    r = _refine(o, d, p, t, nudged, settings=SETTINGS, fix_z_m=0.0, max_iterations=20)
    assert r.accepted and pos_error(r, truth) < 1e-4
    empty = replace(start, pose=None)
    with pytest.raises(RellocError, match="needs a start with a pose"):
        _refine(o, d, p, t, empty, settings=SETTINGS, fix_z_m=0.0)


@pytest.mark.parametrize("n", [1, 2, 5, 249, 1000])
def test_the_fast_95th_percentile_equals_numpys(n: int) -> None:
    v = np.random.default_rng(n).normal(size=n)
    assert solver_module._p95(v) == pytest.approx(float(np.percentile(v, 95.0)), abs=1e-12)


# The height the rays start from (issue 17, section 3).

def climbing_path() -> tuple[np.ndarray, np.ndarray]:
    """The default infinity loop with the dot climbing and sinking 0.2-1.4 m: targets
    at several heights (a drone, a wall), where a shift of the rays' origins and a
    pitch offset move the rays differently."""
    t, dots = default_dot_path()
    dots = dots.copy()
    dots[:, 2] = 0.8 + 0.6 * np.sin(2.0 * math.pi * 1.5 * t / 5.0)
    return t, dots


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 10_000), dz=st.sampled_from([-0.2, 0.2]),
       pitch_deg=st.floats(-6.0, 6.0))
def test_a_person_pointing_from_another_height_is_recovered_where_the_geometry_allows(
    seed: int, dz: float, pitch_deg: float,
) -> None:
    params = ParticipantParams(noise_deg=0.5, bias_deg=0.0, origin_sd_m=0.0, origin_dz_m=dz,
                               pitch_offset_deg=pitch_deg)
    run = simulate_run(seed, params=params, dot_path=climbing_path())
    r = solve_run(run, fix_z_m=0.0)
    model_h = float(run.pairs.origins[:, 2].mean())
    assert r.accepted and r.pose is not None and r.pose.tz == 0.0
    err = r.origin_height_m - (model_h + dz)
    # A sigma is a standard deviation: the error lies within two (and the pairs decide:
    # the sigma is well below the prior's 0.1 m).
    assert abs(err) <= 2.0 * r.sigma_origin_height_m
    assert r.sigma_origin_height_m < 0.7 * SETTINGS.origin_height_sigma_m
    assert pos_error(r, run.true_pose) < 0.05


def test_without_the_height_a_person_pointing_from_lower_is_placed_worse() -> None:
    params = ParticipantParams(noise_deg=0.5, bias_deg=0.0, origin_sd_m=0.0, origin_dz_m=-0.2)
    with_h, without = [], []
    for seed in range(6):
        run = simulate_run(seed, params=params, dot_path=climbing_path())
        with_h.append(pos_error(solve_run(run, fix_z_m=0.0), run.true_pose))
        without.append(pos_error(solve_run(run, fix_z_m=0.0, estimate_origin_height=False),
                                 run.true_pose))
    assert np.median(with_h) < 0.5 * np.median(without)


def arc_path(pose: Pose4, radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Floor dots on an arc at ``radius_m`` around the person (``pose``: base_frame in
    human_footprint), swept 80 deg and back in 5 s at 50 Hz: every dot at one
    distance, so a shift of the rays' origins and a pitch offset look the same."""
    t = np.arange(250) / 50.0
    bearing = math.radians(40.0) * np.sin(2.0 * math.pi * t / 5.0)
    person = pose.inverse()
    human = np.column_stack((radius_m * np.cos(bearing), radius_m * np.sin(bearing),
                             np.zeros_like(t)))
    return t, person.apply(human)


@pytest.mark.parametrize("dz", [-0.2, 0.2])
def test_the_prior_holds_the_height_where_the_pairs_cannot_decide(dz: float) -> None:
    truth = pose_from_stand(3.0, 0.4, -1.0)
    params = ParticipantParams(noise_deg=0.3, bias_deg=0.0, origin_sd_m=0.0, origin_dz_m=dz)
    run = simulate_run(5, params=params, pose=truth, dot_path=arc_path(truth, 2.5))
    r = solve_run(run, fix_z_m=0.0, estimate_lag=False)
    model_h = float(run.pairs.origins[:, 2].mean())
    prior = SETTINGS.origin_height_sigma_m
    assert r.accepted
    # The height stays near the model's (the prior's centre), nearer it than the truth,
    # with the prior's sigma; the pitch offset takes the shift and the pose is kept.
    assert abs(r.origin_height_m - model_h) < 0.5 * prior
    assert abs(r.origin_height_m - model_h) < abs(r.origin_height_m - (model_h + dz))
    assert 0.8 * prior < r.sigma_origin_height_m <= 1.01 * prior
    assert abs(r.pitch_offset_rad) > math.radians(1.0)
    assert pos_error(r, truth) < 0.1


def test_with_tz_free_or_the_prior_off_the_height_is_the_models() -> None:
    run = simulate_run(2, params=ParticipantParams(origin_dz_m=0.2), dot_path=climbing_path())
    model_h = float(run.pairs.origins[:, 2].mean())
    for r in (solve_run(run), solve_run(run, fix_z_m=0.0,
                                        settings=RellocConfig(origin_height_sigma_m=0.0)),
              solve_run(run, fix_z_m=0.0, estimate_origin_height=False)):
        assert r.origin_height_m == pytest.approx(model_h)
        assert math.isnan(r.sigma_origin_height_m)


def test_refine_keeps_and_refines_the_height() -> None:
    params = ParticipantParams(noise_deg=0.5, bias_deg=0.0, origin_sd_m=0.0, origin_dz_m=0.2)
    run = simulate_run(3, params=params, dot_path=climbing_path())
    p = run.pairs
    start = solve_run(run, fix_z_m=0.0)
    kept = _refine(p.origins, p.directions, p.dots, p.t_s, start, settings=SETTINGS,
                   fix_z_m=0.0)
    assert kept.origin_height_m == pytest.approx(start.origin_height_m, abs=0.005)
    assert kept.sigma_origin_height_m == pytest.approx(start.sigma_origin_height_m, rel=0.2)
    nudged = replace(start, origin_height_m=start.origin_height_m - 0.05)
    r = _refine(p.origins, p.directions, p.dots, p.t_s, nudged, settings=SETTINGS, fix_z_m=0.0,
                max_iterations=20)
    # Most of the way back (the prior's weight comes from the errors at the start,
    # larger there, so it pulls a little harder than the batch solve's).
    assert abs(r.origin_height_m - start.origin_height_m) < 0.5 * 0.05


# The lag must hold on each half of the window.

@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_a_true_trailer_still_gets_its_lag(seed: int) -> None:
    params = ParticipantParams(lag_s=0.25, noise_deg=1.0, bias_deg=0.5, origin_sd_m=0.0)
    r = solve_run(simulate_run(seed, params=params), fix_z_m=0.0)
    assert r.lag_s == pytest.approx(0.25, abs=0.05)


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_a_person_who_does_not_trail_is_given_no_lag(seed: int) -> None:
    # The real-like person: a 6 deg offset, a slow 1 deg error, rays meeting off the eyes.
    r = solve_run(simulate_run(seed, params=ParticipantParams(pitch_offset_deg=6.0)),
                  fix_z_m=0.0)
    assert r.lag_s == 0.0


def test_a_lag_that_helps_one_half_only_is_not_kept(monkeypatch: pytest.MonkeyPatch) -> None:
    """The halves' test on its own: the full window's F-test passes, one half gains
    nothing."""
    rng = np.random.default_rng(0)
    n = 200
    fit0 = solver_module._Fit(np.zeros(7), 0.0, np.zeros(4), np.eye(4),
                              np.abs(rng.normal(0.0, 0.02, n)), np.ones(n), [0, 1, 3, 5], 1, 1.0)
    better = fit0.angles.copy()
    better[: n // 2] *= 0.3  # the first half's errors shrink, the second's stay
    fit1 = replace(fit0, angles=better, free=[0, 1, 3, 5, 4])
    assert solver_module._significant(fit0, fit1, 0.01, 0.5)
    assert not solver_module._holds_on_halves(fit0, fit1, 0.01, 0.5)
    both = replace(fit1, angles=fit0.angles * 0.3)
    assert solver_module._holds_on_halves(fit0, both, 0.01, 0.5)


# The prepared layout: one ray's frame by hand (streaming relloc) equals the array's.

@settings(max_examples=200, deadline=None)
@given(d=st.tuples(*(st.floats(-1.0, 1.0) for _ in range(3))).filter(
    lambda v: math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2) > 1e-3))
def test_one_rays_frame_is_the_prepared_arrays_and_orthonormal(
    d: tuple[float, float, float],
) -> None:
    n = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
    unit = (d[0] / n, d[1] / n, d[2] / n)
    pairs = solver_module.prepare_pairs([[0.0, 0.0, 1.6]], [d], [[1.0, 0.0, 0.0]], None)
    frame = pairs.cols[6:15, 0]
    assert frame[6:] == pytest.approx(unit, abs=1e-12)
    assert frame[:6] == pytest.approx(solver_module.ray_frame(*unit), abs=1e-12)
    basis = frame.reshape(3, 3)
    assert basis @ basis.T == pytest.approx(np.eye(3), abs=1e-9)
    # Right-handed (u1, u2, d), u1 horizontal unless the ray is near vertical.
    assert float(np.linalg.det(basis)) == pytest.approx(1.0, abs=1e-9)
    if abs(unit[2]) <= 0.999:
        assert frame[2] == 0.0 and frame[5] >= 0.0


def test_prepared_pairs_drop_bad_rows_sort_by_time_and_count() -> None:
    o = [[0.0, 0.0, 1.6]] * 3
    d = [[1.0, 0.0, -0.5], [0.0, 0.0, 0.0], [2.0, 0.0, -1.0]]
    p = [[1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [3.0, 0.0, 0.0]]
    pairs = solver_module.prepare_pairs(o, d, p, [2.0, 1.0, 0.5])
    assert len(pairs) == 2 and pairs.rejected == 1
    assert pairs.t_s is not None and list(pairs.t_s) == [0.5, 2.0]
    assert list(pairs.cols[3]) == [3.0, 1.0]  # the dots' x, in time order
    with pytest.raises(RellocError, match="shape"):
        solver_module.prepare_pairs([[0.0, 0.0]], d[:1], p[:1], None)


@pytest.mark.parametrize("seed", [0, 3])
def test_a_kept_lag_leaves_the_heights_sigma_at_what_the_pairs_say(seed: int) -> None:
    # Floor targets only: the pairs barely see the height, so its sigma is the prior's
    # 0.1 m with a lag as without one (the prior's weight is taken from the lag fit).
    trailer = solve_run(simulate_run(seed, params=ParticipantParams(lag_s=0.25)), fix_z_m=0.0)
    still = solve_run(simulate_run(seed, params=ParticipantParams(lag_s=0.0)), fix_z_m=0.0)
    assert trailer.lag_s > 0.15 and still.lag_s == 0.0
    assert trailer.sigma_origin_height_m == pytest.approx(still.sigma_origin_height_m, rel=0.1)
    assert 0.08 < trailer.sigma_origin_height_m <= SETTINGS.origin_height_sigma_m
