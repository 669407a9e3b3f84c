"""Streaming relloc (IROS 2018 sec. III): the streaming estimator, updated per pair.

A caller pushes one pair at a time (a ray in ``human_footprint``, the dot in
``base_frame``, the ray's time in seconds) and gets the current estimate back. The
first estimate is a full :func:`solve_relloc` once the window holds ``min_pairs``
pairs (the yaw grid and the lag search: a few milliseconds, once); every later
update is warm-started from the last estimate (:func:`refine_prepared`: one
Levenberg-Marquardt iteration on the current window; with tz held the height the
rays start from is refined with the pose). The window is kept in the solver's own
layout (:class:`PreparedPairs`: each ray's frame computed once, when it is pushed),
so an update prepares nothing.
The batch solve runs again when the warm fit fails the batch rules for
``resolve_after`` updates in a row (the person moved, or the start was wrong).

The window is either the last ``window_s`` seconds or (``window_s=None``) everything
since the last :meth:`StreamingRelloc.reset`: a person standing still keeps pointing
at the same geometry, and their error is mostly slow, so more of the session beats a
short window (``docs/relloc.md``, real recordings). A growing window is thinned
evenly to stay within ``max_pairs``: when it is full every second pair is dropped and
from then on only every second (fourth, ...) pushed pair is kept, so an update costs
the same at the first second and the fortieth.

An estimate is *usable* when the batch rules accept it (the same code:
:func:`refine_relloc` and :func:`solve_relloc` share the checks) and, on top,
its position sigma is below ``usable_sigma_m`` and its residual below
``usable_residual_deg``: so nothing the batch rules reject is ever declared usable.

The figures ``relloc evaluate --streaming`` and ``scripts/bench_relloc.py`` print
are this estimator's, fed a recording's pairs one by one.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from laserturret.config.relloc import RellocConfig
from laserturret.geometry.frames import Pose4
from laserturret.relloc.pairing import Vec3Like
from laserturret.relloc.solver import (
    N_COLUMNS,
    PreparedPairs,
    RellocResult,
    ray_frame,
    refine_prepared,
    solve_prepared,
)

FloatArray = NDArray[np.float64]

#: Warm updates in a row that fail the batch rules before the batch solve runs again.
RESOLVE_AFTER = 25
#: The errors' correlation time (for the sigmas) is measured again every this many
#: updates (0.5 s at 50 Hz); in between the last value holds: it changes slowly.
CORRELATION_EVERY = 25


@dataclass(frozen=True, slots=True)
class StreamingEstimate:
    """The estimate after one push.

    ``pose`` is the pose of ``base_frame`` in ``human_footprint`` (as
    :class:`RellocResult`); ``usable`` says whether a caller may act on it;
    ``result`` holds every quality field and the reason; ``update_ms`` is what this
    push cost; ``cold`` is True when it ran the full batch solve; ``fitted`` is False
    when a growing window thinned this pair away (the estimate is the previous one).
    """

    t_s: float
    pose: Pose4 | None
    usable: bool
    result: RellocResult
    update_ms: float
    cold: bool
    fitted: bool = True


def path_flatness(dots: FloatArray) -> float:
    """How far the dots ``(N, 3)`` spread in a second direction: the second singular
    value of the centred dots over the first (0 for a straight segment; the relloc
    infinity shape of listing B.6 gives 0.41, a triangle about 0.5)."""
    return _flatness_of_rows(np.ascontiguousarray(np.asarray(dots, dtype=np.float64).T))


def _flatness_of_rows(dots: FloatArray) -> float:
    """:func:`path_flatness` of dots ``(3, N)``, from the eigenvalues of their 3x3
    scatter matrix (the singular values squared): one small LAPACK call instead of
    an SVD of every dot."""
    centred = dots - (dots.sum(axis=1) / dots.shape[1])[:, None]
    lam = np.linalg.eigvalsh(centred @ centred.T)
    return math.sqrt(max(float(lam[1]), 0.0) / float(lam[2])) if lam[2] > 0.0 else 0.0


class StreamingRelloc:
    """A relloc estimator over a sliding or a growing window, updated per pair.

    Not thread-safe: push from one thread. Memory is bounded: the window lives in
    preallocated arrays of ``capacity`` pairs (a sliding window drops the pairs older
    than ``window_s`` or beyond ``capacity``; a growing one, ``window_s=None``, is
    thinned to at most ``max_pairs``).
    """

    def __init__(
        self,
        settings: RellocConfig,
        *,
        window_s: float | None = None,
        max_pairs: int = 200,
        fix_z_m: float | None = 0.0,
        usable_sigma_m: float = 0.2,
        usable_residual_deg: float = 5.0,
        usable_min_s: float = 3.0,
        usable_min_flatness: float = 0.35,
        capacity: int = 1024,
        iterations: int = 1,
        refresh_every: int = 0,
        estimate_origin_height: bool = True,
    ) -> None:
        if window_s is not None and not window_s > 0.0:
            raise ValueError("window_s must be positive (None: a growing window)")
        if capacity < max(settings.min_pairs, 5):
            raise ValueError("capacity must hold at least min_pairs pairs")
        if window_s is None and not 2 * max(settings.min_pairs, 5) <= max_pairs <= capacity:
            raise ValueError("max_pairs must lie between twice min_pairs and capacity")
        self._settings = settings
        self._window_s = window_s
        self._max_pairs = max_pairs
        self._fix_z_m = fix_z_m
        self._usable_sigma_m = usable_sigma_m
        self._usable_residual_deg = usable_residual_deg
        self._usable_min_s = usable_min_s
        self._usable_min_flatness = usable_min_flatness
        # Every this many fitted updates the batch solve runs again (0: only on failure):
        # the warm fit keeps the lag of its start, a growing window's lag moves.
        self._iterations = iterations
        self._refresh_every = refresh_every
        self._since_refresh = 0
        self._estimate_origin_height = estimate_origin_height
        self._t = np.zeros(capacity)
        # The window in the solver's layout: one column per pair (PreparedPairs.cols).
        self._cols = np.zeros((N_COLUMNS, capacity))
        self._start = 0
        self._end = 0
        self._last: RellocResult | None = None
        self._last_usable = False
        self._failures = 0
        self._since_tau = 0
        # Growing window: keep every ``_keep_every``-th pushed pair; ``_pushed`` counts.
        self._keep_every = 1
        self._pushed = 0

    def __len__(self) -> int:
        return self._end - self._start

    @property
    def window(self) -> PreparedPairs:
        """The pairs the next update fits, in the solver's layout (views of the
        estimator's arrays: valid until the next push)."""
        return PreparedPairs(self._cols[:, self._start:self._end],
                             self._t[self._start:self._end])

    def reset(self) -> None:
        """Forget the window and the estimate (a new session)."""
        self._start = self._end = 0
        self._last = None
        self._last_usable = False
        self._failures = 0
        self._keep_every = 1
        self._pushed = 0

    def push(
        self, t_s: float, origin: Vec3Like, direction: Vec3Like, dot: Vec3Like
    ) -> StreamingEstimate | None:
        """Add a pair (times must not go backwards) and update the estimate.

        Returns None while the window holds fewer than ``min_pairs`` pairs, or if the
        pair is refused (a non-finite value, a zero direction, a time going back).
        """
        t0 = time.perf_counter_ns()
        ox, oy, oz = float(origin[0]), float(origin[1]), float(origin[2])
        dx, dy, dz = float(direction[0]), float(direction[1]), float(direction[2])
        px, py, pz = float(dot[0]), float(dot[1]), float(dot[2])
        norm = math.sqrt(dx * dx + dy * dy + dz * dz)
        if not (math.isfinite(t_s) and all(math.isfinite(v) for v in (ox, oy, oz, px, py, pz))
                and math.isfinite(norm) and norm > 1e-12) or (
            len(self) and t_s < self._t[self._end - 1]
        ):
            return None
        dx, dy, dz = dx / norm, dy / norm, dz / norm
        row = (ox, oy, oz, px, py, pz, *ray_frame(dx, dy, dz), dx, dy, dz)
        self._pushed += 1
        if self._window_s is None and (self._pushed - 1) % self._keep_every:
            last = self._last
            if last is None:
                return None
            return StreamingEstimate(t_s, last.pose, self._last_usable, last,
                                     (time.perf_counter_ns() - t0) / 1e6, False, fitted=False)
        self._append(t_s, row)
        if len(self) < max(self._settings.min_pairs, 5):
            return None
        pairs = self.window
        self._since_refresh += 1
        cold = self._last is None or self._last.pose is None or (
            self._refresh_every > 0 and self._since_refresh >= self._refresh_every)
        if not cold:
            assert self._last is not None
            self._since_tau += 1
            fresh = self._since_tau >= CORRELATION_EVERY
            if fresh:
                self._since_tau = 0
            result = refine_prepared(pairs, self._last, settings=self._settings,
                                     fix_z_m=self._fix_z_m, max_iterations=self._iterations,
                                     reuse_correlation=not fresh,
                                     estimate_origin_height=self._estimate_origin_height)
            self._failures = 0 if result.accepted else self._failures + 1
            cold = self._failures >= RESOLVE_AFTER
        if cold:
            self._since_refresh = 0
            result = solve_prepared(pairs, settings=self._settings, fix_z_m=self._fix_z_m,
                                    estimate_origin_height=self._estimate_origin_height)
            self._failures = 0
        self._last = result
        self._last_usable = self._usable(result)
        return StreamingEstimate(t_s, result.pose, self._last_usable, result,
                                 (time.perf_counter_ns() - t0) / 1e6, cold)

    def _usable(self, result: RellocResult) -> bool:
        """Whether a caller may act on ``result``, an estimate on the current window."""
        t = self._t[self._start:self._end]
        return (result.accepted and result.residual_deg < self._usable_residual_deg
                and max(result.sigma_tx_m, result.sigma_ty_m) < self._usable_sigma_m
                and float(t[-1] - t[0]) >= self._usable_min_s
                and _flatness_of_rows(self._cols[3:6, self._start:self._end])
                >= self._usable_min_flatness)

    def _append(self, t_s: float, row: tuple[float, ...]) -> None:
        if self._window_s is None:
            self._append_growing(t_s, row)
            return
        cap = len(self._t)
        if self._end == cap:  # compact: move the live window to the front
            n = len(self)
            self._t[:n] = self._t[self._start:self._end]
            self._cols[:, :n] = self._cols[:, self._start:self._end]
            self._start, self._end = 0, n
            if n == cap:
                self._start = 1
        self._t[self._end] = t_s
        self._cols[:, self._end] = row
        self._end += 1
        cutoff = t_s - self._window_s
        while self._t[self._start] < cutoff:
            self._start += 1

    def _append_growing(self, t_s: float, row: tuple[float, ...]) -> None:
        """Append to the growing window; when it holds ``max_pairs``, keep every second
        pair and from now on every second pair pushed (the spacing stays even). The
        window always starts at index 0 and holds at most ``max_pairs <= capacity``."""
        if self._end >= self._max_pairs:
            n = (self._end + 1) // 2
            self._t[:n] = self._t[:self._end:2].copy()
            self._cols[:, :n] = self._cols[:, :self._end:2].copy()
            self._end = n
            self._keep_every *= 2
        self._t[self._end] = t_s
        self._cols[:, self._end] = row
        self._end += 1
