"""Benchmark: our relloc solver against the published method on the same simulated runs.

Usage: ``PYTHONPATH=src python scripts/bench_relloc.py [--runs N] [--seed S]``.
Prints one JSON line: ``{"conditions": [{lag_s, noise_deg, glances, ours: {...},
baseline: {...}, ours_free_z: {...}}, ...], ...}`` with, per method, the median and
90th-percentile position error (m), yaw error (deg) and solve time (ms), and the
fraction of runs accepted.

Position error is the horizontal distance between the true and the estimated turret
position in the human frame (the translation of ``base_frame`` in
``human_footprint``). The baseline is the published method
(``laserturret.relloc.baseline``): the plain mean-angle cost (eq. 1.20),
``scipy.optimize.minimize`` with its defaults (BFGS, finite-difference gradients) from
the zero pose, accepted when the residual is below 10 degrees. "ours" is
``solve_relloc`` with the default config and tz held at 0, as deployed (``base_frame``
and ``human_footprint`` both have their origin on the floor); ``ours_free_z``
estimates tz too, so it gets exactly the baseline's information. Every method sees
the same pairs; the runs interleave the methods so machine load hits them alike.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import platform
from pathlib import Path

import numpy as np

from laserturret.config.relloc import RellocConfig
from laserturret.geometry.frames import wrap_angle
from laserturret.geometry.pointing import BodyMeasures, PointingModel
from laserturret.relloc.baseline import PUBLISHED_THRESHOLD_DEG, solve_published
from laserturret.relloc.evaluate import (
    evaluate_recording,
    load_recording,
    stream_session,
    summarize,
    summarize_streams,
    windows,
)
from laserturret.relloc.participant import ParticipantParams, SimulatedRun, simulate_run
from laserturret.relloc.solver import solve_relloc
from laserturret.relloc.streaming import StreamingRelloc
from laserturret.runtime.compose import build_solver_settings

#: The default ``[relloc]`` settings.
SETTINGS = build_solver_settings(RellocConfig())

#: The round-1 conditions (white noise 2 or 4 deg, a 1 deg bias drifting over ~6 s, no
#: vertical offset, rays meeting at the model's eyes), kept so results compare across
#: rounds, then the person the real recording shows (the participant's defaults: no
#: lag, a 6 deg vertical offset, a slow 1 deg error, rays meeting 0.1 m (SD per axis)
#: off the eyes), standing still and trailing by 0.25 s.
CONDITIONS: tuple[tuple[str, ParticipantParams], ...] = (
    ("lag 0, noise 2",
     ParticipantParams(lag_s=0.0, noise_deg=2.0, bias_period_s=6.0, origin_sd_m=0.0)),
    ("lag 0.25, noise 2",
     ParticipantParams(lag_s=0.25, noise_deg=2.0, bias_period_s=6.0, origin_sd_m=0.0)),
    ("lag 0.25, noise 4, 5 % glances",
     ParticipantParams(lag_s=0.25, noise_deg=4.0, bias_period_s=6.0, glance_fraction=0.05,
                       origin_sd_m=0.0)),
    ("like the real recording", ParticipantParams(pitch_offset_deg=6.0)),
    ("like the real recording, lag 0.25", ParticipantParams(lag_s=0.25, pitch_offset_deg=6.0)),
)
#: The real recording, when present (users do not have it): by --recording, else this
#: environment variable, else the shared data next to the repository.
RECORDING_ENV = "LASERTURRET_RELLOC_RECORDING"
DEFAULT_RECORDING = (Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
                     / "iros2018_relloc_triangle.npz")
#: A Myo on the upper arm (the arm along the sensor's -x), the published body: eyes
#: 1.70 m, shoulder 1.47 m on the body axis, arm 0.70 m; and the upper-arm ray (from
#: the shoulder along the upper arm: eye height = shoulder height).
MYO_MODELS = {
    "eye-finger": PointingModel(BodyMeasures(1.70, 1.47, 0.0, 0.52, 0.18),
                                arm_axis=(-1.0, 0.0, 0.0)),
    "upper-arm": PointingModel(BodyMeasures(1.47, 1.47, 0.0, 0.52, 0.18),
                               arm_axis=(-1.0, 0.0, 0.0)),
}
#: Simulated runs pushed pair by pair through streaming relloc for its update time.
STREAMING_RUNS = 20


def baseline(run: SimulatedRun) -> tuple[np.ndarray, float, float]:
    """The published solve: pose [tx, ty, tz, yaw], residual (deg), time (ms)."""
    res = solve_published(run.pairs.origins, run.pairs.directions, run.pairs.dots)
    return res.pose.as_array(), res.residual_deg, res.solve_ms


def summary(
    pos: list[float], yaw: list[float], ms: list[float], ok: list[bool]
) -> dict[str, float]:
    return {
        "pos_median_m": round(float(np.median(pos)), 4),
        "pos_p90_m": round(float(np.percentile(pos, 90)), 4),
        "yaw_median_deg": round(float(np.median(yaw)), 3),
        "yaw_p90_deg": round(float(np.percentile(yaw, 90)), 3),
        "solve_median_ms": round(float(np.median(ms)), 3),
        "solve_p90_ms": round(float(np.percentile(ms, 90)), 3),
        "accepted_fraction": round(float(np.mean(ok)), 3),
    }


def simulated(name: str, params: ParticipantParams, runs: int, seed: int,
              n_pairs: list[int]) -> dict[str, object]:
    rows: dict[str, tuple[list[float], list[float], list[float], list[bool]]] = {
        k: ([], [], [], []) for k in ("ours", "baseline", "ours_free_z")
    }
    lags: list[float] = []
    within: list[bool] = []
    for i in range(runs):
        run = simulate_run(seed + i, params=params)
        truth = run.true_pose
        pr = run.pairs
        n_pairs.append(len(pr))
        for key, fix_z in (("ours", 0.0), ("ours_free_z", None)):
            gc.collect()  # the simulation's garbage is not the solver's time
            r = solve_relloc(pr.origins, pr.directions, pr.dots, pr.t_s, fix_z_m=fix_z,
                             settings=SETTINGS)
            assert r.pose is not None
            rows[key][0].append(math.hypot(r.pose.tx - truth.tx, r.pose.ty - truth.ty))
            rows[key][1].append(abs(math.degrees(wrap_angle(r.pose.yaw - truth.yaw))))
            rows[key][2].append(r.solve_ms)
            rows[key][3].append(r.accepted)
            if key == "ours":
                lags.append(r.lag_s)
                within += [abs(r.pose.tx - truth.tx) < r.sigma_tx_m,
                           abs(r.pose.ty - truth.ty) < r.sigma_ty_m]
        gc.collect()
        x, resid, ms = baseline(run)
        rows["baseline"][0].append(math.hypot(x[0] - truth.tx, x[1] - truth.ty))
        rows["baseline"][1].append(abs(math.degrees(wrap_angle(float(x[3]) - truth.yaw))))
        rows["baseline"][2].append(ms)
        rows["baseline"][3].append(resid < PUBLISHED_THRESHOLD_DEG)
    entry: dict[str, object] = {
        "condition": name, "lag_s": params.lag_s, "noise_deg": params.noise_deg,
        "bias_deg": params.bias_deg, "bias_period_s": params.bias_period_s,
        "pitch_offset_deg": params.pitch_offset_deg, "glances": params.glance_fraction,
        "origin_sd_m": params.origin_sd_m,
    }
    for key, vals in rows.items():
        entry[key] = summary(*vals)
    lag_err = np.abs(np.asarray(lags) - params.lag_s)
    entry["ours"]["lag_median_s"] = round(float(np.median(lags)), 4)  # type: ignore[index]
    entry["ours"]["lag_p90_abs_error_s"] = round(float(np.percentile(lag_err, 90)), 4)  # type: ignore[index]
    entry["ours"]["sigma_coverage"] = round(float(np.mean(within)), 3)  # type: ignore[index]
    return entry


def real(path: Path) -> list[dict[str, object]]:
    """The real recording through ``relloc evaluate``'s chain, per ray model: 5 s
    windows, growing windows (from the session's start to the same ends), and
    streaming relloc (growing, as deployed) scored at the same ends."""
    rec = load_recording(path)
    out: list[dict[str, object]] = []
    for name, model in MYO_MODELS.items():
        for label, growing in (("5 s windows", False), ("growing windows", True)):
            results = evaluate_recording(rec, model, SETTINGS, growing=growing)
            s = summarize(results)
            out.append({"condition": f"real recording, {name} rays, {label}",
                        "recording": path.name, "windows": s["windows"],
                        "accepted": s["accepted"], "ours": s["ours"], "baseline": s["baseline"],
                        "ours_sigma_coverage": s["sigma_coverage"]})
        marks = windows(rec, 5.0, 2.5)
        streams = [stream_session(rec, model, SETTINGS, k, checkpoints=marks)
                   for k in range(len(rec.sessions))]
        st = summarize_streams(streams)
        out.append({"condition": f"real recording, {name} rays, streaming (growing)",
                    "recording": path.name, "windows": len(marks),
                    "usable": st["usable_windows"],
                    "streaming": {"pos_median_m": st["pos_median_m"],
                                  "pos_p90_m": st["pos_p90_m"],
                                  "update_p90_ms": st["update_p90_ms"]},
                    "first_usable_s": [st.first_usable_s for st in streams]})
    return out


def streaming_update_ms(seed: int) -> list[float]:
    """Warm update times of streaming relloc over simulated 50 Hz runs (5 s, 250 pairs;
    the default growing window thins to at most 200)."""
    ms: list[float] = []
    for i in range(STREAMING_RUNS):
        pr = simulate_run(seed + i, params=ParticipantParams(pitch_offset_deg=6.0)).pairs
        stream = StreamingRelloc(SETTINGS)
        gc.collect()
        for k in range(len(pr)):
            est = stream.push(float(pr.t_s[k]), pr.origins[k], pr.directions[k], pr.dots[k])
            if est is not None and est.fitted and not est.cold:
                ms.append(est.update_ms)
    return ms


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=200, help="runs per condition (default 200)")
    parser.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    parser.add_argument("--recording", type=Path, default=None,
                        help=f"real recording (default ${RECORDING_ENV}, else {DEFAULT_RECORDING})")
    args = parser.parse_args()
    n_pairs: list[int] = []
    out = [simulated(name, params, args.runs, args.seed, n_pairs) for name, params in CONDITIONS]
    path = args.recording or Path(os.environ.get(RECORDING_ENV, DEFAULT_RECORDING))
    skipped = None
    if path.is_file():
        out.extend(real(path))
    else:
        skipped = f"{path}: not found, real-recording condition skipped"
    ms = streaming_update_ms(args.seed)
    print(json.dumps({
        "conditions": out,
        "real_recording_skipped": skipped,
        "runs_per_condition": args.runs,
        "pairs_per_run_median": int(np.median(n_pairs)),
        "streaming_update_median_ms": round(float(np.median(ms)), 3),
        "streaming_update_p90_ms": round(float(np.percentile(ms, 90)), 3),
        "machine": {"cpus": os.cpu_count(), "load_1min": round(os.getloadavg()[0], 2),
                    "python": platform.python_version()},
    }))


if __name__ == "__main__":
    main()
