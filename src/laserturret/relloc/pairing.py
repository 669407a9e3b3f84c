"""Pairing laser dots with pointing rays for relloc.

Two bounded ring buffers, filled from the 50 Hz event loop:

* dots in ``base_frame`` (metres), the *commanded* dot stamped when the command is
  written to the servo bus;
* rays in ``human_footprint`` (origin and direction, metres), stamped when the IMU
  sample arrives.

Stamps are ``time.monotonic_ns()`` values. A push is O(1) and allocates nothing
beyond a few Python floats: values are written into preallocated numpy arrays, the
oldest entry is overwritten when a buffer is full, so memory stays bounded however
long it runs. Pairing happens once per relloc, off the hot path: each ray is paired
with the dot linearly interpolated at ``ray time - lag``; rays with no dot on both
sides within ``max_gap_s`` are skipped and counted.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
#: A 3-vector as a sequence or an array (both index to floats).
Vec3Like = Sequence[float] | FloatArray

NS_PER_S = 1_000_000_000


@dataclass(frozen=True, slots=True)
class PairSet:
    """Pairs ready for the solver.

    ``t_s`` are the ray stamps in seconds (``stamp_ns / 1e9``), ``origins`` and
    ``directions`` the rays in ``human_footprint``, ``dots`` the dot in
    ``base_frame`` at ``t - lag``; all ``(N,)`` or ``(N, 3)``. ``n_invalid`` counts
    rays refused at push (no point, NaN, zero direction, stamp going backwards) since
    the last clear; ``n_unpaired`` the buffered rays with no dot within the gap.
    """

    t_s: FloatArray
    origins: FloatArray
    directions: FloatArray
    dots: FloatArray
    n_invalid: int
    n_unpaired: int

    def __len__(self) -> int:
        return len(self.t_s)


class _Ring:
    """A fixed-capacity ring of int64 stamps with ``width`` float values each."""

    __slots__ = ("_count", "_head", "_stamp", "_values", "overwritten")

    def __init__(self, capacity: int, width: int) -> None:
        self._stamp = np.zeros(capacity, dtype=np.int64)
        self._values = np.zeros((capacity, width), dtype=np.float64)
        self._head = 0
        self._count = 0
        self.overwritten = 0

    def __len__(self) -> int:
        return self._count

    @property
    def capacity(self) -> int:
        return len(self._stamp)

    def last_stamp(self) -> int | None:
        if self._count == 0:
            return None
        return int(self._stamp[self._head - 1])

    def push(self, stamp_ns: int, values: Sequence[float]) -> None:
        i = self._head
        self._stamp[i] = stamp_ns
        row = self._values[i]
        for j, v in enumerate(values):
            row[j] = v
        self._head = (i + 1) % len(self._stamp)
        if self._count < len(self._stamp):
            self._count += 1
        else:
            self.overwritten += 1

    def ordered(self) -> tuple[NDArray[np.int64], FloatArray]:
        """Copies of the stamps and values, oldest first."""
        cap, n, h = len(self._stamp), self._count, self._head
        idx = (np.arange(n) + (h - n)) % cap
        return self._stamp[idx], self._values[idx]

    def clear(self) -> None:
        self._head = 0
        self._count = 0
        self.overwritten = 0


class PairingBuffer:
    """Bounded buffers of timestamped dots and rays, and their pairing.

    Not thread-safe: push and pair from the same thread (the event loop), then hand
    the :class:`PairSet` (plain copies) to a worker for the solve.
    """

    def __init__(self, capacity: int = 1024, max_gap_s: float = 0.1) -> None:
        if capacity < 2:
            raise ValueError("capacity must be at least 2")
        if not max_gap_s > 0.0:
            raise ValueError("max_gap_s must be positive")
        self._dots = _Ring(capacity, 3)
        self._rays = _Ring(capacity, 6)
        self._max_gap_ns = round(max_gap_s * NS_PER_S)
        self.n_invalid_rays = 0
        self.n_invalid_dots = 0

    @property
    def capacity(self) -> int:
        """Entries kept per stream; older ones are overwritten."""
        return self._dots.capacity

    @property
    def n_dots(self) -> int:
        """Dots buffered now."""
        return len(self._dots)

    @property
    def n_rays(self) -> int:
        """Rays buffered now."""
        return len(self._rays)

    @property
    def n_overwritten(self) -> int:
        """Dots and rays dropped because a buffer was full (since the last clear)."""
        return self._dots.overwritten + self._rays.overwritten

    def push_dot(self, stamp_ns: int, p_base: Vec3Like) -> bool:
        """Buffer a commanded dot (``base_frame``, metres) stamped at the bus write.

        Returns False (and counts it) for a non-finite dot or a stamp older than the
        last dot's.
        """
        x, y, z = float(p_base[0]), float(p_base[1]), float(p_base[2])
        last = self._dots.last_stamp()
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)) or (
            last is not None and stamp_ns < last
        ):
            self.n_invalid_dots += 1
            return False
        self._dots.push(stamp_ns, (x, y, z))
        return True

    def push_ray(
        self, stamp_ns: int, origin: Vec3Like | None, direction: Vec3Like | None
    ) -> bool:
        """Buffer a pointing ray (``human_footprint``) stamped at IMU arrival.

        ``None`` stands for "no ray" (the model gave no point). Returns False (and
        counts it) for no ray, a non-finite value, a zero direction or a stamp older
        than the last ray's.
        """
        last = self._rays.last_stamp()
        if origin is None or direction is None or (last is not None and stamp_ns < last):
            self.n_invalid_rays += 1
            return False
        v = (float(origin[0]), float(origin[1]), float(origin[2]),
             float(direction[0]), float(direction[1]), float(direction[2]))
        norm2 = v[3] * v[3] + v[4] * v[4] + v[5] * v[5]
        if not (all(math.isfinite(c) for c in v) and norm2 > 0.0):
            self.n_invalid_rays += 1
            return False
        self._rays.push(stamp_ns, v)
        return True

    def pairs(self, lag_s: float = 0.0, since_ns: int | None = None) -> PairSet:
        """Pair every buffered ray (stamped at or after ``since_ns``) with the dot at
        ``ray time - lag_s``, linearly interpolated between the two dots around it.

        A ray whose shifted time has no dot before and after it, or whose two dots
        are more than ``max_gap_s`` apart, is skipped and counted in ``n_unpaired``.
        """
        rt, rv = self._rays.ordered()
        if since_ns is not None:
            keep = rt >= since_ns
            rt, rv = rt[keep], rv[keep]
        dt, dv = self._dots.ordered()
        lag_ns = round(lag_s * NS_PER_S)
        s = rt - lag_ns
        ok = np.zeros(len(rt), dtype=bool)
        dots = np.zeros((len(rt), 3))
        if len(dt) >= 1:
            hi = np.searchsorted(dt, s, side="left")
            exact = (hi < len(dt)) & (dt[np.minimum(hi, len(dt) - 1)] == s)
            # An exact stamp match pairs with that dot alone (lo == hi, span 0).
            lo = np.where(exact, hi, hi - 1)
            inside = (lo >= 0) & (hi < len(dt))
            lo_c = np.clip(lo, 0, len(dt) - 1)
            hi_c = np.clip(hi, 0, len(dt) - 1)
            span = dt[hi_c] - dt[lo_c]
            ok = inside & (span <= self._max_gap_ns)
            frac = np.where(span > 0, (s - dt[lo_c]) / np.maximum(span, 1), 0.0)
            dots = dv[lo_c] + frac[:, None] * (dv[hi_c] - dv[lo_c])
        return PairSet(
            t_s=(rt[ok] / NS_PER_S).astype(np.float64),
            origins=rv[ok, :3].copy(),
            directions=rv[ok, 3:].copy(),
            dots=dots[ok],
            n_invalid=self.n_invalid_rays,
            n_unpaired=int(len(rt) - ok.sum()),
        )

    def clear(self) -> None:
        """Forget every dot and ray and reset the counters (a new relloc starts)."""
        self._dots.clear()
        self._rays.clear()
        self.n_invalid_rays = 0
        self.n_invalid_dots = 0
