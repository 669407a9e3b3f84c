"""The published relloc method, as a baseline to measure ours against.

IROS 2018 sec. III and its code: the plain mean unsigned angle (thesis eq. 1.20)
minimised by ``scipy.optimize.minimize`` with its defaults (BFGS, finite-difference
gradients) from the zero pose, all four parameters free, no outlier handling,
accepted when the residual is below 10 degrees. Same frames as the solver: rays in
``human_footprint``, dots in ``base_frame``, ``p_human = Rz(yaw) p_base + t``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize  # type: ignore[import-untyped]  # scipy ships no stubs

from laserturret.geometry.frames import Pose4, wrap_angle

FloatArray = NDArray[np.float64]

#: The published acceptance threshold on the mean angle (degrees).
PUBLISHED_THRESHOLD_DEG = 10.0


@dataclass(frozen=True, slots=True)
class BaselineResult:
    """The published estimate: pose, residual (eq. 1.20, degrees), acceptance, time."""

    pose: Pose4
    residual_deg: float
    accepted: bool
    solve_ms: float


def mean_angle_rad(x: FloatArray, o: FloatArray, d_unit: FloatArray, p: FloatArray) -> float:
    """Eq. 1.20 for the pose ``x = [tx, ty, tz, yaw]`` (radians)."""
    c, s = math.cos(x[3]), math.sin(x[3])
    q = np.column_stack((c * p[:, 0] - s * p[:, 1] + x[0], s * p[:, 0] + c * p[:, 1] + x[1],
                         p[:, 2] + x[2])) - o
    cos = np.einsum("ij,ij->i", q, d_unit) / np.linalg.norm(q, axis=1)
    return float(np.arccos(np.clip(cos, -1.0, 1.0)).mean())


def solve_published(origins: ArrayLike, directions: ArrayLike, dots: ArrayLike) -> BaselineResult:
    """The published solve on ``(N, 3)`` origins, directions (any length) and dots."""
    o = np.asarray(origins, dtype=np.float64)
    d = np.asarray(directions, dtype=np.float64)
    p = np.asarray(dots, dtype=np.float64)
    dn = d / np.linalg.norm(d, axis=1, keepdims=True)
    start = time.perf_counter_ns()
    res = minimize(mean_angle_rad, np.zeros(4), args=(o, dn, p))
    ms = (time.perf_counter_ns() - start) / 1e6
    x = np.asarray(res.x, dtype=np.float64)
    residual = math.degrees(float(res.fun))
    return BaselineResult(Pose4(float(x[0]), float(x[1]), float(x[2]), wrap_angle(float(x[3]))),
                          residual, residual < PUBLISHED_THRESHOLD_DEG, ms)
