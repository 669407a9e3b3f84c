"""Benchmark the geometry hot paths; prints one JSON line.

Keys: ``ik_scalar_us`` (one :meth:`Turret.inverse` call on a float triple),
``ik_batch_us_per_point`` (:meth:`Turret.inverse_batch` on 10,000 floor targets,
per point), ``ray_us`` (one ``PointingModel.ray(quat)`` call). Each figure is the
best of several repeats, so that other load on the machine inflates it as little as
possible.

Run: ``PYTHONPATH=src python scripts/bench_geometry.py``.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable

import numpy as np

from laserturret.config import load_settings
from laserturret.geometry.turret import Turret
from laserturret.runtime.compose import build_pointing, build_turret

BATCH_POINTS = 10_000
SCALAR_CALLS = 20_000
REPEATS = 7
SEED = 2


def _best_s(fn: Callable[[], object], repeats: int = REPEATS) -> float:
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        fn()
        best = min(best, (time.perf_counter_ns() - t0) * 1e-9)
    return best


def _floor_targets(rng: np.random.Generator, n: int) -> np.ndarray:
    r = rng.uniform(0.5, 6.0, n)
    a = rng.uniform(-2.5, 2.5, n)
    return np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros(n)])


def bench_ik(turret: Turret) -> tuple[float, float]:
    """``(scalar_us, batch_us_per_point)``."""
    rng = np.random.default_rng(SEED)
    targets = [tuple(float(c) for c in p) for p in _floor_targets(rng, 1000)]
    calls = [targets[i % len(targets)] for i in range(SCALAR_CALLS)]
    inverse = turret.inverse

    def scalar() -> None:
        for p in calls:
            inverse(p)

    batch = _floor_targets(rng, BATCH_POINTS)
    scalar_us = _best_s(scalar) / SCALAR_CALLS * 1e6
    batch_us = _best_s(lambda: turret.inverse_batch(batch)) / BATCH_POINTS * 1e6
    return scalar_us, batch_us


def bench_ray() -> float:
    """Microseconds per pointing ray with the configured body and mounting."""
    settings = load_settings()
    model = build_pointing(settings.body, settings.pointing)
    rng = np.random.default_rng(SEED)
    quats = rng.normal(size=(1000, 4))
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    qs = list(quats)
    calls = 5000

    def run() -> None:
        for i in range(calls):
            model.ray(qs[i % len(qs)])

    return _best_s(run) / calls * 1e6


def main() -> None:
    """Run every benchmark and print the JSON line."""
    turret = build_turret(load_settings().turret)
    scalar_us, batch_us = bench_ik(turret)
    ray_us = bench_ray()
    print(json.dumps({
        "ik_scalar_us": round(scalar_us, 3),
        "ik_batch_us_per_point": round(batch_us, 4),
        "ray_us": round(ray_us, 3),
    }))


if __name__ == "__main__":
    main()
