"""Dwell detection (thesis 3.6.2, listing B.7) and trajectory decimation (thesis 3.6.3).

A dwell is the user holding the pointed floor point still: the last ``N`` samples
(150 = 3 s at 50 Hz) all lie within ``threshold_m`` of the oldest of them. The
thesis text speaks of the average distance, its listing B.7 of the largest; we use
the largest (every sample within the threshold), as the listing and the issue do.

Decimation keeps a point of a drawn trajectory only when it lies at least
``min_spacing_m`` (0.20 m) from the last kept point; spacing 0 keeps every point.
Points are 2D ``(x, y)`` floor coordinates in any one frame, metres.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class DwellDetector:
    """Fires when the last ``samples`` points all lie within ``threshold_m`` of the oldest.

    Feed one point per tick with :meth:`push`. The buffer is a preallocated numpy
    ring: a push writes two floats, and once the ring is full the check is one
    vectorised pass over preallocated scratch arrays (no allocation, no Python loop
    over the samples). It keeps firing while the dwell lasts; call :meth:`clear`
    after acting on it (listing B.8 does). A non-finite sample (no floor point this
    tick) breaks the dwell: the buffer is cleared.
    """

    __slots__ = (
        "_buf", "_count", "_d2", "_diff", "_head", "_ref", "_thr2", "samples", "threshold_m",
    )

    def __init__(self, samples: int = 150, threshold_m: float = 0.15) -> None:
        """A detector over ``samples`` points with distance ``threshold_m`` (metres).

        Raises:
            ValueError: fewer than 2 samples or a non-positive threshold.
        """
        if samples < 2:
            raise ValueError("samples must be at least 2")
        if not threshold_m > 0.0:
            raise ValueError("threshold_m must be positive")
        self.samples = samples
        self.threshold_m = float(threshold_m)
        self._thr2 = self.threshold_m**2
        self._buf = np.zeros((samples, 2))
        self._diff = np.zeros((samples, 2))
        self._d2 = np.zeros(samples)
        self._ref = np.zeros(2)
        self._head = 0  # where the next sample goes; the oldest sample when full
        self._count = 0

    def __len__(self) -> int:
        """Samples held (at most ``samples``)."""
        return self._count

    @property
    def oldest(self) -> tuple[float, float] | None:
        """The oldest sample held (the dwell's anchor), or ``None`` when empty."""
        if self._count == 0:
            return None
        i = self._head if self._count == self.samples else 0
        return float(self._buf[i, 0]), float(self._buf[i, 1])

    def push(self, x_m: float, y_m: float) -> bool:
        """Add a sample; ``True`` when the last ``samples`` samples form a dwell."""
        if not (math.isfinite(x_m) and math.isfinite(y_m)):
            self.clear()
            return False
        self._buf[self._head, 0] = x_m
        self._buf[self._head, 1] = y_m
        self._head = (self._head + 1) % self.samples
        if self._count < self.samples:
            self._count += 1
            if self._count < self.samples:
                return False
        # Full ring: _head now indexes the oldest sample.
        ox = self._buf[self._head, 0]
        oy = self._buf[self._head, 1]
        # Cheap reject first: the newest sample (just written) must be close.
        if (x_m - ox) ** 2 + (y_m - oy) ** 2 > self._thr2:
            return False
        self._ref[0] = ox
        self._ref[1] = oy
        np.subtract(self._buf, self._ref, out=self._diff)
        np.multiply(self._diff, self._diff, out=self._diff)
        np.add(self._diff[:, 0], self._diff[:, 1], out=self._d2)
        return bool(self._d2.max() <= self._thr2)

    def clear(self) -> None:
        """Forget every sample (after a detected dwell, or when pointing is lost)."""
        self._head = 0
        self._count = 0


class Decimator:
    """Streaming decimation: keep a point only ``min_spacing_m`` from the last kept one."""

    __slots__ = ("_last", "min_spacing_m")

    def __init__(self, min_spacing_m: float = 0.20) -> None:
        """``min_spacing_m`` in metres; 0 keeps every point.

        Raises:
            ValueError: a negative spacing.
        """
        if not min_spacing_m >= 0.0:
            raise ValueError("min_spacing_m must not be negative")
        self.min_spacing_m = float(min_spacing_m)
        self._last: tuple[float, float] | None = None

    def push(self, x_m: float, y_m: float) -> bool:
        """Whether to keep this point (the first one is always kept; non-finite never)."""
        if not (math.isfinite(x_m) and math.isfinite(y_m)):
            return False
        if self._last is not None and (
            math.hypot(x_m - self._last[0], y_m - self._last[1]) < self.min_spacing_m
        ):
            return False
        self._last = (x_m, y_m)
        return True

    def reset(self) -> None:
        """Start a new trajectory: the next point is kept."""
        self._last = None


def decimate(points: FloatArray, min_spacing_m: float = 0.20) -> FloatArray:
    """The points of ``(M, 2)`` ``points`` that :class:`Decimator` keeps, in order."""
    p = np.asarray(points, dtype=np.float64)
    d = Decimator(min_spacing_m)
    keep = [d.push(float(x), float(y)) for x, y in p[:, :2]]
    return p[np.asarray(keep, dtype=bool)] if keep else p[:0].copy()
