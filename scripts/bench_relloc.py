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

import numpy as np

from laserturret.config.relloc import RellocConfig
from laserturret.geometry.frames import wrap_angle
from laserturret.relloc.baseline import PUBLISHED_THRESHOLD_DEG, solve_published
from laserturret.relloc.participant import ParticipantParams, SimulatedRun, simulate_run
from laserturret.relloc.solver import solve_relloc
from laserturret.runtime.compose import build_solver_settings

#: The default ``[relloc]`` settings.
SETTINGS = build_solver_settings(RellocConfig())

CONDITIONS = ((0.0, 2.0, 0.0), (0.25, 2.0, 0.0), (0.25, 4.0, 0.05))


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=200, help="runs per condition (default 200)")
    parser.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    args = parser.parse_args()
    params = ParticipantParams()
    out = []
    n_pairs: list[int] = []
    for lag, noise, glances in CONDITIONS:
        rows: dict[str, tuple[list[float], list[float], list[float], list[bool]]] = {
            k: ([], [], [], []) for k in ("ours", "baseline", "ours_free_z")
        }
        lags: list[float] = []
        for i in range(args.runs):
            run = simulate_run(
                args.seed + i,
                params=ParticipantParams(lag_s=lag, noise_deg=noise, glance_fraction=glances,
                                         bias_deg=params.bias_deg),
            )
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
            gc.collect()
            x, resid, ms = baseline(run)
            rows["baseline"][0].append(math.hypot(x[0] - truth.tx, x[1] - truth.ty))
            rows["baseline"][1].append(abs(math.degrees(wrap_angle(float(x[3]) - truth.yaw))))
            rows["baseline"][2].append(ms)
            rows["baseline"][3].append(resid < PUBLISHED_THRESHOLD_DEG)
        entry: dict[str, object] = {"lag_s": lag, "noise_deg": noise, "glances": glances}
        for key, vals in rows.items():
            entry[key] = summary(*vals)
        lag_err = np.abs(np.asarray(lags) - lag)
        entry["ours"]["lag_median_s"] = round(float(np.median(lags)), 4)  # type: ignore[index]
        entry["ours"]["lag_p90_abs_error_s"] = round(float(np.percentile(lag_err, 90)), 4)  # type: ignore[index]
        out.append(entry)
    print(json.dumps({
        "conditions": out,
        "runs_per_condition": args.runs,
        "pairs_per_run_median": int(np.median(n_pairs)),
        "bias_deg": params.bias_deg,
        "machine": {"cpus": os.cpu_count(), "load_1min": round(os.getloadavg()[0], 2),
                    "python": platform.python_version()},
    }))


if __name__ == "__main__":
    main()
