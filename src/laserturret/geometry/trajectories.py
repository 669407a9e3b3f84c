"""Dot trajectories on a horizontal plane in ``base_frame``, sampled at a fixed rate.

The relloc trajectory is the thesis' infinity shape (listing B.6, a lemniscate of
Gerono-like curve scaled by ``2 / (3 - cos 2t)``); circle and polyline complete the
set. :func:`resample_constant_speed` turns any sampled path into points equally
spaced along its arc length, i.e. a constant-speed dot when played at a fixed rate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Listing B.6 starts its angle at -90 degrees: the dot starts at the shape's
#: centre, where the two lobes cross, heading towards -x and -y.
INFINITY_START_RAD = -math.pi / 2


@dataclass(frozen=True, slots=True)
class Trajectory:
    """``points_base`` ``(N, 3)`` metres in ``base_frame``, one every ``1 / rate_hz`` s."""

    points_base: FloatArray
    rate_hz: float

    @property
    def duration_s(self) -> float:
        """Time to play every point once."""
        return len(self.points_base) / self.rate_hz

    def __len__(self) -> int:
        return len(self.points_base)


def _count(duration_s: float, rate_hz: float) -> int:
    if not (duration_s > 0.0 and rate_hz > 0.0):
        raise ValueError("duration_s and rate_hz must be positive")
    n = round(duration_s * rate_hz)
    if n < 2:
        raise ValueError("a trajectory needs at least 2 points")
    return n


def infinity(
    center_m: tuple[float, float] = (1.5, 0.0),
    size_m: float = 1.0,
    duration_s: float = 5.0,
    rate_hz: float = 50.0,
    z_m: float = 0.0,
) -> Trajectory:
    """The infinity shape of listing B.6, one loop in ``duration_s``.

    With ``a = size_m`` (listing B.6 uses 100 cm) and ``t`` running from -90 degrees
    over one full turn in ``round(duration_s * rate_hz)`` equal steps::

        s = 2 / (3 - cos 2t)
        x = cx + a s sin(2t) / 2
        y = cy - a s cos(t)

    The shape spans ``+-a`` along y and ``+-a / (2 sqrt 2)`` along x. Defaults: 5 s
    at 50 Hz = 250 points (thesis 3.4.1).
    """
    if not size_m > 0.0:
        raise ValueError("size_m must be positive")
    n = _count(duration_s, rate_hz)
    t = INFINITY_START_RAD + np.arange(n) * (2.0 * np.pi / n)
    s = 2.0 / (3.0 - np.cos(2.0 * t))
    x = center_m[0] + size_m * s * np.sin(2.0 * t) / 2.0
    y = center_m[1] - size_m * s * np.cos(t)
    return Trajectory(np.stack([x, y, np.full(n, float(z_m))], axis=1), float(rate_hz))


def circle(
    center_m: tuple[float, float],
    radius_m: float,
    duration_s: float,
    rate_hz: float = 50.0,
    z_m: float = 0.0,
) -> Trajectory:
    """One counter-clockwise loop of a circle at constant speed, starting at +x."""
    if not radius_m > 0.0:
        raise ValueError("radius_m must be positive")
    n = _count(duration_s, rate_hz)
    a = np.arange(n) * (2.0 * np.pi / n)
    return Trajectory(
        np.stack(
            [center_m[0] + radius_m * np.cos(a), center_m[1] + radius_m * np.sin(a),
             np.full(n, float(z_m))],
            axis=1,
        ),
        float(rate_hz),
    )


def polyline(
    vertices_m: Sequence[tuple[float, float]] | FloatArray,
    speed_mps: float,
    rate_hz: float = 50.0,
    z_m: float = 0.0,
) -> Trajectory:
    """The polyline through ``vertices_m`` ``(M, 2)``, walked at ``speed_mps``.

    Points are ``speed_mps / rate_hz`` apart along the path, starting at the first
    vertex; the last vertex is appended when the spacing does not land on it.
    """
    if not (speed_mps > 0.0 and rate_hz > 0.0):
        raise ValueError("speed_mps and rate_hz must be positive")
    xy = resample_constant_speed(np.asarray(vertices_m, dtype=np.float64), speed_mps / rate_hz)
    return Trajectory(np.column_stack([xy, np.full(len(xy), float(z_m))]), float(rate_hz))


def resample_constant_speed(points: FloatArray, spacing_m: float) -> FloatArray:
    """``points`` ``(M, D)`` resampled every ``spacing_m`` of arc length.

    The path is the polyline through ``points``; the output starts at its first
    point, consecutive outputs are ``spacing_m`` apart *along the path*, and its
    last point is appended when the spacing does not land on it (so the path is
    never cut short). Repeated points are fine.

    Raises:
        ValueError: fewer than 2 points, a non-positive spacing or non-finite input.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or len(p) < 2:
        raise ValueError("need at least 2 points of shape (M, D)")
    if not (spacing_m > 0.0 and np.isfinite(p).all()):
        raise ValueError("spacing_m must be positive and the points finite")
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    # np.interp needs strictly increasing arc lengths: drop repeated points.
    keep = np.concatenate([[True], seg > 0.0])
    p = np.asarray(p[keep], dtype=np.float64)
    seg = seg[seg > 0.0]
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    total = float(arc[-1])
    if total == 0.0:
        return p[:1].copy()
    # Tiny slack so that a spacing dividing the length exactly still lands on the end.
    s = np.arange(0.0, total * (1.0 + 1e-12), spacing_m)
    if total - s[-1] > 1e-9 * max(total, 1.0):
        s = np.append(s, total)
    s[-1] = min(s[-1], total)
    out: FloatArray = np.column_stack([np.interp(s, arc, p[:, k]) for k in range(p.shape[1])])
    return out
