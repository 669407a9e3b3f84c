"""The relloc solver: the pose of ``base_frame`` in ``human_footprint`` from pairs.

Input: pairs of a pointing ray in ``human_footprint`` (origin at the eyes, any
non-zero direction) and the laser dot in ``base_frame``, metres, optionally with the
ray's time in seconds. Output: ``Pose4`` with ``p_human = Rz(yaw) p_base + t``
minimising the mean unsigned angle between each ray and the ray from the same origin
to the transformed dot (thesis eqs. 1.20, 1.21).

What differs from the published method (BFGS, numeric gradients, zero start):

* **Starts over yaw.** The IMU's yaw origin is arbitrary, so a zero start can land
  in the wrong basin. For a fixed yaw the translation minimising the summed squared
  point-to-ray distance is linear least squares; a yaw grid with that closed-form
  translation costs O(N + grid) and gives starts close to the optimum.
* **Levenberg-Marquardt with analytic derivatives.** The Gauss-Newton matrix comes
  from each pair's 2-vector error in the tangent plane of its ray (the angle to first
  order, and smooth at zero where the angle is not); the step uses the exact gradient
  of the angle cost, so the minimum found is that of the angle cost.
* **A robust loss** (Cauchy or soft-L1 on the angle, scale from config) so glances
  away cannot drag the pose.
* **A per-person vertical pointing offset** (with tz held): every ray raised by one
  fitted angle, as real people point a few degrees off what they look at.
* **The height the person points from** (with tz held): every ray origin shifted
  up or down by one fitted height, the error of the body model's eye or shoulder
  height, under a Gaussian prior centred on the model's height where the pairs
  cannot tell it from the pitch offset (all dots on the floor at one distance).
  ``base_frame`` and ``human_footprint`` stay on the floor (tz held).
* **The lag** between the dot and the arm as a further parameter (the dot path is
  re-interpolated at ``t - lag`` with a C1 cubic Hermite spline, so the derivative is
  exact), kept only if it passes an F-test against the lag-0 fit that counts only
  the independent errors (the residual's correlation time), on the whole window
  and on each of its halves.
* **Quality**: mean angle, standard deviations from the Gauss-Newton covariance
  inflated by the correlation time, plus the body model's error (which no number
  of pairs reduces), pairs used/rejected/outliers, and an
  accept/reject reason, physically implausible poses included.

:func:`refine_relloc` is the warm update of streaming relloc: a few iterations from
a previous estimate, with the same checks.
"""

from __future__ import annotations

import asyncio
import functools
import math
import time
from collections.abc import Callable
from concurrent.futures import Executor
from dataclasses import dataclass
from enum import Enum

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import fdtrc  # type: ignore[import-untyped]  # scipy ships no stubs

from laserturret.config.relloc import RellocConfig
from laserturret.errors import RellocError
from laserturret.geometry.frames import Pose4, wrap_angle

FloatArray = NDArray[np.float64]

# Parameter layout of the full vector; a mask selects the free ones. _PITCH is the
# person's vertical pointing offset: every ray is raised by it (radians). _ORIGIN is
# the vertical shift of every ray's origin from the body model's eye (or shoulder)
# height (metres): where the person really points from.
_TX, _TY, _TZ, _YAW, _LAG, _PITCH, _ORIGIN = range(7)
_N_PARAMS = 7

# LM damping: start small (the grid start is near the optimum); grow fast on a failed
# step, shrink on success; give up when the damping makes steps vanish.
_LAMBDA_START = 1e-3
_LAMBDA_UP = 4.0
_LAMBDA_DOWN = 1.0 / 3.0
_LAMBDA_MAX = 1e10
# Stop when a step moves no parameter more than this (metres / radians / seconds:
# 10 um, 10 urad, 10 us, far below any physical resolution), or the cost falls by
# less than this fraction (1e-7 cost a quarter more iterations for < 0.1 mm).
_STEP_TOL = 1e-5
_COST_RTOL = 1e-5
# Each grid start gets this many iterations; only the best one is run to the end.
_PROBE_ITERATIONS = 2
# Below this sine the tangent error has no direction and angle/sine is taken as 1.
_TINY_SINE = 1e-14
# Lag values tried (with the lag-0 pose) before the lag is refined jointly.
_LAG_SCAN = 5
# The inverse Gauss-Newton matrix is meaningless above this condition number.
_MAX_CONDITION = 1e12
# No error variance is taken below this angle squared (an IMU resolves about 0.01 deg):
# on exact rays what is left is convergence residue, which no extra parameter explains.
_ANGLE_FLOOR_RAD = math.radians(0.01)


class RellocReason(Enum):
    """Why a relloc estimate was accepted or rejected."""

    ACCEPTED = "accepted"
    RESIDUAL_TOO_HIGH = "residual above the threshold"
    TOO_FEW_PAIRS = "too few usable pairs"
    DEGENERATE_GEOMETRY = "the dots span too small an angle from the user"
    IMPLAUSIBLE_POSE = "the turret would be under the floor, far above or beyond pointing range"
    AT_LIMIT = "the lag or the pitch offset sits at the edge of its range"
    TOO_UNCERTAIN = "the position's standard deviation is above the limit"


@dataclass(frozen=True, slots=True)
class RellocResult:
    """A relloc estimate and its quality.

    ``pose`` is the pose of ``base_frame`` in ``human_footprint`` (None when there
    were too few pairs to try). ``residual_deg`` is eq. 1.20, the mean angle over all
    used pairs. ``lag_s`` is how long the arm trails the dot (negative: leads),
    relative to the times the pairs were built with; 0 unless the lag passed the
    test. Sigmas come from the Gauss-Newton covariance of the fit, inflated by the
    residual's correlation time (``correlation_pairs``, in pairs); the position sigmas
    add ``body_sigma_m`` in quadrature (where the person's rays really meet, off the
    vertical through the eyes: no number of pairs reduces it). ``pitch_offset_rad``
    is how far every ray was raised (0 unless tz is held); ``detail`` gives the
    numbers behind a rejection.
    """

    pose: Pose4 | None
    residual_deg: float
    accepted: bool
    reason: RellocReason
    n_pairs: int
    n_rejected: int
    n_outliers: int
    lag_s: float
    sigma_tx_m: float
    sigma_ty_m: float
    sigma_yaw_rad: float
    span_deg: float
    solve_ms: float
    iterations: int
    pitch_offset_rad: float = 0.0
    detail: str = ""
    correlation_pairs: float = 1.0
    origin_height_m: float = math.nan
    sigma_origin_height_m: float = math.nan


@dataclass(frozen=True, slots=True)
class _Path:
    """The dot path for re-interpolation with a C1 cubic Hermite spline.

    ``t_s`` are the strictly increasing knot times; row ``k`` of ``segments`` holds
    segment ``k``'s four Hermite control vectors ``[p_k, h m_k, p_k+1, h m_k+1]``
    (``h`` the segment length, ``m`` central-difference tangents) so one fancy index
    fetches everything a query needs.
    """

    t_s: FloatArray
    segments: FloatArray

    @staticmethod
    def build(t_s: FloatArray, p: FloatArray) -> _Path | None:
        """The path through dots ``p`` ``(M, 3)`` at times ``t_s`` (repeats dropped);
        ``None`` with fewer than two distinct times: no path to shift along."""
        order = np.argsort(t_s, kind="stable")
        t, q = t_s[order], p[order]
        keep = np.concatenate(([True], np.diff(t) > 0.0))
        t, q = t[keep], q[keep]
        if len(t) < 2:
            return None
        m = np.gradient(q, t, axis=0)
        h = np.diff(t)[:, None]
        seg = np.hstack((q[:-1], h * m[:-1], q[1:], h * m[1:]))
        return _Path(t, seg)

    def at(self, s: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Positions and time derivatives ``(N, 3)`` at times ``s``; held outside the path."""
        t = self.t_s
        k = np.minimum(np.maximum(np.searchsorted(t, s, side="right") - 1, 0), len(t) - 2)
        t0 = np.take(t, k)
        h = np.take(t, k + 1) - t0
        u = np.minimum(np.maximum((s - t0) / h, 0.0), 1.0)
        u2 = u * u
        u3 = u2 * u
        seg = np.take(self.segments, k, axis=0).reshape(-1, 4, 3)
        basis = np.column_stack((2 * u3 - 3 * u2 + 1, u3 - 2 * u2 + u, 3 * u2 - 2 * u3, u3 - u2))
        dbasis = np.column_stack((6 * (u2 - u), 3 * u2 - 4 * u + 1, 6 * (u - u2), 3 * u2 - 2 * u))
        dbasis /= h[:, None]
        dbasis[(s < t[0]) | (s > t[-1])] = 0.0
        pos = np.einsum("nk,nkj->nj", basis, seg)
        vel = np.einsum("nk,nkj->nj", dbasis, seg)
        return pos, vel


def _loss_weights(kind: str, z: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``rho(z)`` and ``rho'(z)`` for ``z = (angle/scale)^2``."""
    if kind == "linear":
        return z, np.ones_like(z)
    if kind == "soft_l1":
        r = np.sqrt(1.0 + z)
        return 2.0 * (r - 1.0), 1.0 / r
    return np.log1p(z), 1.0 / (1.0 + z)


#: Rows of :attr:`PreparedPairs.cols`: the ray origin, the dot, then the ray's
#: orthonormal frame ``(u1, u2, d)`` (u1 horizontal to the left of the ray, u2 = d x u1
#: upward, d the unit direction), three rows each.
_ORIGIN_ROWS = slice(0, 3)
_DOT_ROWS = slice(3, 6)
_FRAME_ROWS = slice(6, 15)
N_COLUMNS = 15


def ray_frame(dx: float, dy: float, dz: float) -> tuple[float, ...]:
    """``u1`` then ``u2`` (six floats) of the unit direction ``(dx, dy, dz)``, as
    :func:`prepare_pairs` makes them (one pair, without numpy's per-call cost).

    u1 is ``z x d`` normalised, or ``x x d`` for a near-vertical ray; u2 = d x u1.
    """
    if abs(dz) > 0.999:
        ax, ay, az = 0.0, -dz, dy
    else:
        ax, ay, az = -dy, dx, 0.0
    r = 1.0 / math.sqrt(ax * ax + ay * ay + az * az)
    ax, ay, az = ax * r, ay * r, az * r
    return ax, ay, az, dy * az - dz * ay, dz * ax - dx * az, dx * ay - dy * ax


@dataclass(frozen=True, slots=True)
class PreparedPairs:
    """Validated pairs in the layout the solver works in.

    ``cols`` is ``(15, N)``: the ray origins (``human_footprint``, metres), the dots
    (``base_frame``, metres) and each ray's orthonormal frame ``(u1, u2, d)``, three
    rows each (see :func:`ray_frame`); ``t_s`` the rays' times (seconds, not
    decreasing) or None; ``rejected`` how many input rows were unusable. Streaming
    relloc keeps its window in this layout, so an update prepares nothing.
    """

    cols: FloatArray
    t_s: FloatArray | None
    rejected: int = 0

    def __len__(self) -> int:
        return int(self.cols.shape[1])


def prepare_pairs(
    origins: ArrayLike, directions: ArrayLike, dots: ArrayLike, t_s: ArrayLike | None
) -> PreparedPairs:
    """Validate the pairs, drop unusable rows (non-finite, zero direction), sort them
    by time and compute each ray's frame.

    Raises:
        RellocError: arrays of the wrong shape or length.
    """
    o = np.asarray(origins, dtype=np.float64)
    d = np.asarray(directions, dtype=np.float64)
    p = np.asarray(dots, dtype=np.float64)
    for name, arr in (("origins", o), ("directions", d), ("dots", p)):
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise RellocError(f"{name} must have shape (N, 3), got {arr.shape}")
    if not (len(o) == len(d) == len(p)):
        raise RellocError(f"origins, directions and dots differ in length: {len(o)}, {len(d)}, "
                          f"{len(p)}")
    t = None if t_s is None else np.asarray(t_s, dtype=np.float64).reshape(-1)
    if t is not None and len(t) != len(o):
        raise RellocError(f"t_s has {len(t)} entries for {len(o)} pairs")
    dn = np.linalg.norm(d, axis=1)
    ok = np.isfinite(o).all(1) & np.isfinite(d).all(1) & np.isfinite(p).all(1) & (dn > 1e-12)
    if t is not None:
        ok &= np.isfinite(t)
    rejected = int(len(o) - ok.sum())
    if rejected:
        d = d[ok] / dn[ok, None]
        o, p = o[ok], p[ok]
        t = None if t is None else t[ok]
    else:
        d = d / dn[:, None]
    if t is not None and len(t) > 1 and not bool((t[1:] >= t[:-1]).all()):
        order = np.argsort(t, kind="stable")
        o, d, p, t = o[order], d[order], p[order], t[order]
    cols = np.empty((N_COLUMNS, len(o)))
    cols[_ORIGIN_ROWS] = o.T
    cols[_DOT_ROWS] = p.T
    dx, dy, dz = d.T
    vertical = np.abs(dz) > 0.999
    # z x d = (-dy, dx, 0); for a vertical ray x x d = (0, -dz, dy).
    u1 = np.stack((np.where(vertical, 0.0, -dy), np.where(vertical, -dz, dx),
                   np.where(vertical, dy, 0.0)))
    u1 /= np.sqrt((u1 * u1).sum(axis=0))
    cols[6:9] = u1
    cols[9:12] = np.cross(d, u1.T).T
    cols[12:15] = d.T
    return PreparedPairs(cols, t, rejected)


class _Problem:
    """The prepared pairs and the cost, its gradient and Gauss-Newton matrix.

    Arrays are ``(3, N)`` (one row per component): on a few hundred pairs numpy's
    per-call overhead dominates, and a call on all three components at once costs
    about what one on a single component does.
    """

    def __init__(
        self, pairs: PreparedPairs, path: _Path | None, loss: str, scale_rad: float
    ) -> None:
        cols = pairs.cols
        self.O = cols[_ORIGIN_ROWS]
        self.P = cols[_DOT_ROWS]
        # The ray frames as (3 vectors u1, u2, d; 3 components; N).
        self.B = cols[_FRAME_ROWS].reshape(3, 3, -1)
        self.t = pairs.t_s
        self.path = path
        self.loss = loss
        self.scale2 = scale_rad * scale_rad
        self.n = len(pairs)
        # (N, 3) views for the closed-form starts and the checks.
        self.o = self.O.T
        self.d = self.B[2].T
        self.dots = self.P.T
        # Gaussian priors centred on 0, as weights in the units of the cost (see
        # _prior_weight): 0.5 * prior[j] * x[j]^2 is added per parameter.
        self.prior = np.zeros(_N_PARAMS)

    def prior_cost(self, x: FloatArray) -> float:
        """The priors' part of the cost at ``x``."""
        return 0.5 * float((self.prior * x * x).sum())

    def _frames(self, x: FloatArray) -> FloatArray:
        """``(u1, u2, d)`` ``(3, 3, N)`` of every ray raised by the pitch offset
        ``x[_PITCH]``: a rotation in the (d, u2) plane."""
        delta = float(x[_PITCH])
        if delta == 0.0:
            return self.B
        c, s = math.cos(delta), math.sin(delta)
        rot = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
        # Per component k: rot @ B[:, k, :].
        return np.asarray(np.matmul(rot, self.B.transpose(1, 0, 2)).transpose(1, 0, 2))

    def _components(
        self, x: FloatArray, lag_free: bool
    ) -> tuple[FloatArray, FloatArray | None, FloatArray]:
        """Dots ``(3, N)``, their velocities (with the lag) and ``q`` ``(3, N)``, the
        transformed dot minus the ray origin."""
        if self.path is None or self.t is None or (not lag_free and x[_LAG] == 0.0):
            p = self.P
            v = None
        else:
            pa, va = self.path.at(self.t - float(x[_LAG]))
            p, v = pa.T, va.T
        c, s = math.cos(x[_YAW]), math.sin(x[_YAW])
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        q = rot @ p
        q -= self.O
        q += np.array([[x[_TX]], [x[_TY]], [x[_TZ] - x[_ORIGIN]]])
        return p, v, q

    def q_vectors(self, x: FloatArray) -> FloatArray:
        """``(3, N)`` vectors from each ray origin to its transformed dot."""
        return self._components(x, False)[2]

    def angles(self, x: FloatArray, lag_free: bool) -> FloatArray:
        """The per-pair angle (radians) between each ray and the ray to its dot."""
        q = self._components(x, lag_free)[2]
        abc = np.einsum("ijn,jn->in", self._frames(x), q)
        return np.asarray(np.arctan2(np.hypot(abc[0], abc[1]), abc[2]))

    def tangent_errors(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The signed per-pair error ``(N,)`` across (``u1``, horizontal) and along
        (``u2``, upward) each ray: the unit vector to the dot in the ray's tangent plane."""
        q = self._components(x, x[_LAG] != 0.0)[2]
        ab = (self._frames(x)[:2] * q).sum(axis=1) / np.sqrt((q * q).sum(axis=0))
        return ab[0], ab[1]

    def cost(self, x: FloatArray, lag_free: bool) -> float:
        """Half the robust cost, ``scale^2 / 2 * sum rho((angle/scale)^2)``."""
        th = self.angles(x, lag_free)
        rho, _ = _loss_weights(self.loss, th * th / self.scale2)
        return 0.5 * self.scale2 * float(rho.sum()) + self.prior_cost(x)

    def linearize(
        self, x: FloatArray, free: list[int]
    ) -> tuple[float, FloatArray, FloatArray, FloatArray, FloatArray]:
        """Half the robust cost, its gradient, the Gauss-Newton matrix, angles, weights.

        The gradient is exact. The matrix is ``sum w J^T J`` with ``J`` the Jacobian of
        the tangent-plane error ``(u1 . q/|q|, u2 . q/|q|)``, which is the angle to first
        order and, unlike the angle, smooth at zero.
        """
        p, v, q = self._components(x, _LAG in free)
        frames = self._frames(x)
        r = 1.0 / np.sqrt(np.einsum("in,in->n", q, q))
        qh = q * r
        abc = np.einsum("ijn,jn->in", frames, qh)
        a, b, c = abc
        sin = np.hypot(a, b)
        th = np.arctan2(sin, c)
        # angle / sine, 1 where the tangent error has no direction.
        k = np.divide(th, sin, out=np.ones(self.n), where=sin > _TINY_SINE)
        rho, w = _loss_weights(self.loss, th * th / self.scale2)
        # d(a, b)/dq = (u - (u . q^) q^) / |q| for u = u1, u2: (2, 3, N).
        jq = (frames[:2] - abc[:2, None, :] * qh) * r
        # w times the exact gradient of angle^2/2 in q: -(angle/sin)(d - cos q^)/|q|.
        wk = w * k
        gq = (frames[2] - c * qh) * -(wk * r)
        # The gradient in q's components summed over the pairs (translations, origin).
        gsum = gq.sum(axis=1)
        cy, sy = math.cos(x[_YAW]), math.sin(x[_YAW])
        jac = np.empty((len(free), 2, self.n))
        g = np.empty(len(free))
        for col, j in enumerate(free):
            if j == _YAW:
                # dq/dyaw = dRz/dyaw p (no z part).
                dq = np.array([[-sy, -cy, 0.0], [cy, -sy, 0.0]]) @ p
                jac[col] = np.einsum("ijn,jn->in", jq[:, :2], dq)
                g[col] = float(np.einsum("in,in->", gq[:2], dq))
            elif j == _LAG:
                assert v is not None
                # dq/dlag = -Rz v: the dot is taken earlier along its path.
                dq = np.array([[-cy, sy, 0.0], [-sy, -cy, 0.0], [0.0, 0.0, -1.0]]) @ v
                jac[col] = np.einsum("ijn,jn->in", jq, dq)
                g[col] = float(np.einsum("in,in->", gq, dq))
            elif j == _PITCH:
                # Raising the ray turns (d, u2) in their plane: d(a, b)/d(delta) = (0, -c),
                # and the angle changes by -b/sin per radian.
                jac[col, 0] = 0.0
                jac[col, 1] = -c
                g[col] = -float(wk @ b)
            elif j == _ORIGIN:
                # Raising the origins lowers q's z as lowering tz would.
                jac[col] = -jq[:, 2]
                g[col] = -float(gsum[2])
            else:
                jac[col] = jq[:, j]
                g[col] = float(gsum[j])
        flat = jac.reshape(len(free), -1)
        h = (jac * w).reshape(len(free), -1) @ flat.T
        prior = self.prior[free]
        if prior.any():
            g += prior * x[free]
            h[np.diag_indices_from(h)] += prior
        return 0.5 * self.scale2 * float(rho.sum()) + self.prior_cost(x), g, h, th, w


@dataclass(frozen=True, slots=True)
class _Fit:
    x: FloatArray
    cost: float
    g: FloatArray
    h: FloatArray
    angles: FloatArray
    weights: FloatArray
    free: list[int]
    iterations: int
    lam: float


def _levenberg_marquardt(
    prob: _Problem,
    x0: FloatArray,
    free: list[int],
    lag_bounds: tuple[float, float],
    max_iterations: int,
    resume: _Fit | None = None,
    pitch_max_rad: float = 0.0,
    last_trial_cost_only: bool = False,
    set_prior: Callable[[FloatArray, FloatArray], None] | None = None,
) -> _Fit:
    """Minimise the robust cost over the ``free`` parameters from ``x0`` (or ``resume``).

    ``last_trial_cost_only``: the last iteration's trial point gets its angles and cost
    but not a new Jacobian (the warm update of streaming relloc: a step from a close
    start barely changes the Gauss-Newton matrix, which then comes from the start).
    ``set_prior(angles, weights)`` sets ``prob.prior`` from the errors at ``x0`` (the
    start's linearization, no extra pass over the pairs); the start's cost, gradient
    and matrix get the new prior's terms.
    """
    if resume is not None:
        x, cost, g, h, th, w, lam = (resume.x, resume.cost, resume.g, resume.h, resume.angles,
                                     resume.weights, resume.lam)
        done = resume.iterations
    else:
        x = x0.copy()
        cost, g, h, th, w = prob.linearize(x, free)
        if set_prior is not None:
            before = prob.prior.tolist()
            set_prior(th, w)
            for col, (j, now) in enumerate(zip(free, prob.prior[free].tolist(), strict=True)):
                added = now - before[j]
                if added:
                    xj = float(x[j])
                    cost += 0.5 * added * xj * xj
                    g[col] += added * xj
                    h[col, col] += added
        lam, done = _LAMBDA_START, 0
    it = 0
    while it < max_iterations:
        it += 1
        diag = np.diag(h)
        floor = 1e-12 * max(float(diag.max()), 1e-300)
        try:
            step = np.linalg.solve(h + lam * np.diag(np.maximum(diag, floor)), -g)
        except np.linalg.LinAlgError:
            break
        xn = x.copy()
        xn[free] += step
        if _LAG in free:
            xn[_LAG] = min(max(xn[_LAG], lag_bounds[0]), lag_bounds[1])
        if _PITCH in free:
            xn[_PITCH] = min(max(xn[_PITCH], -pitch_max_rad), pitch_max_rad)
        if last_trial_cost_only and it == max_iterations:
            th_n = prob.angles(xn, _LAG in free)
            rho_n, w_n = _loss_weights(prob.loss, th_n * th_n / prob.scale2)
            trial = (0.5 * prob.scale2 * float(rho_n.sum()) + prob.prior_cost(xn), g, h, th_n,
                     w_n)
        else:
            trial = prob.linearize(xn, free)
        if trial[0] < cost:
            moved = float(np.abs(xn - x).max())
            drop = cost - trial[0]
            x = xn
            cost, g, h, th, w = trial
            lam = max(lam * _LAMBDA_DOWN, 1e-12)
            if moved < _STEP_TOL or drop <= _COST_RTOL * cost:
                break
        else:
            lam *= _LAMBDA_UP
            if lam > _LAMBDA_MAX or float(np.abs(step).max()) < _STEP_TOL:
                break
    return _Fit(x, cost, g, h, th, w, free, done + it, lam)


def _grid_starts(
    prob: _Problem, fix_z_m: float | None, grid: int, starts: int
) -> list[FloatArray]:
    """Start poses: yaw grid, each with the closed-form least-squares translation.

    For a fixed yaw, ``t`` minimises ``sum |(I - d d^T)(Rz p + t - o)|^2``; the
    normal matrix ``sum (I - d d^T)`` does not depend on the yaw and the right-hand
    side is ``cos(yaw) A + sin(yaw) B + C``, so the whole grid costs O(N + grid).
    """
    d, p, o = prob.d, prob.dots, prob.o

    def msum(vecs: FloatArray) -> FloatArray:
        return np.asarray(vecs.sum(axis=0) - d.T @ np.einsum("ij,ij->i", d, vecs))

    s_mat = prob.n * np.eye(3) - d.T @ d
    zeros = np.zeros(len(p))
    a_vec = msum(np.column_stack((p[:, 0], p[:, 1], zeros)))
    b_vec = msum(np.column_stack((-p[:, 1], p[:, 0], zeros)))
    c_vec = msum(np.column_stack((zeros, zeros, p[:, 2]))) - msum(o)
    yaws = np.linspace(-math.pi, math.pi, grid, endpoint=False)
    rhs = -(np.outer(np.cos(yaws), a_vec) + np.outer(np.sin(yaws), b_vec) + c_vec)  # (K, 3)
    if fix_z_m is None:
        t = np.linalg.lstsq(s_mat, rhs.T, rcond=None)[0].T
    else:
        rhs2 = rhs[:, :2] - s_mat[:2, 2] * fix_z_m
        txy = np.linalg.lstsq(s_mat[:2, :2], rhs2.T, rcond=None)[0].T
        t = np.column_stack((txy, np.full(grid, fix_z_m)))
    # Mean angle of every grid pose at once: (K, N, 3).
    cy, sy = np.cos(yaws)[:, None], np.sin(yaws)[:, None]
    q = np.empty((grid, len(p), 3))
    q[:, :, 0] = cy * p[:, 0] - sy * p[:, 1] + t[:, :1] - o[:, 0]
    q[:, :, 1] = sy * p[:, 0] + cy * p[:, 1] + t[:, 1:2] - o[:, 1]
    q[:, :, 2] = p[:, 2] + t[:, 2:3] - o[:, 2]
    qn = np.linalg.norm(q, axis=2)
    cos = np.clip(np.einsum("kij,ij->ki", q, d) / qn, -1.0, 1.0)
    score = np.arccos(cos).mean(axis=1)
    local = np.flatnonzero((score <= np.roll(score, 1)) & (score <= np.roll(score, -1)))
    order = local[np.argsort(score[local])]
    rest = np.setdiff1d(np.argsort(score), order, assume_unique=True)
    chosen = np.concatenate((order, rest))[:starts]
    return [np.array([t[k, 0], t[k, 1], t[k, 2], yaws[k], 0.0, 0.0, 0.0]) for k in chosen]


def _p95(v: FloatArray) -> float:
    """``np.percentile(v, 95)`` (linear interpolation) by partial sort: a fraction of
    the call overhead, which dominates on a few hundred values."""
    pos = 0.95 * (len(v) - 1)
    lo = int(pos)
    hi = min(lo + 1, len(v) - 1)
    part = v.copy()
    part.partition((lo, hi))
    return float(part[lo] + (pos - lo) * (part[hi] - part[lo]))


def _span_deg(q: FloatArray) -> float:
    """Angular extent of the fitted dots seen from the ray origins (degrees), from
    ``q`` ``(3, N)``, the vectors from each origin to its transformed dot.

    Twice the 95th-percentile angle from the mean direction: robust to a few stray
    pairs, and equal to the full angle for a symmetric spread.
    """
    u = q / np.sqrt((q * q).sum(axis=0))
    mean = u.sum(axis=1)
    norm = math.sqrt(float(mean @ mean))
    if norm < 1e-9 * u.shape[1]:
        return 180.0
    ang = np.arccos(np.minimum(np.maximum((mean / norm) @ u, -1.0), 1.0))
    return math.degrees(2.0 * _p95(ang))


def solve_relloc(
    origins: ArrayLike,
    directions: ArrayLike,
    dots: ArrayLike,
    t_s: ArrayLike | None = None,
    *,
    settings: RellocConfig,
    fix_z_m: float | None = None,
    estimate_lag: bool = True,
    dot_path: tuple[ArrayLike, ArrayLike] | None = None,
    estimate_origin_height: bool = True,
) -> RellocResult:
    """Estimate the pose of ``base_frame`` in ``human_footprint`` from pairs.

    Args:
        origins: ``(N, 3)`` ray origins in ``human_footprint`` (metres).
        directions: ``(N, 3)`` ray directions, any non-zero length.
        dots: ``(N, 3)`` laser dots in ``base_frame`` (metres) paired with each ray.
        t_s: ``(N,)`` ray times (seconds); needed to estimate the lag.
        settings: solver and acceptance settings (the composition root builds them
            from ``[relloc]``).
        fix_z_m: hold ``tz`` at this value (both frames on the floor: 0); the
            person's vertical pointing offset is then estimated too (within
            ``pitch_offset_max_deg``).
        estimate_lag: try the lag within the configured range (needs ``t_s``).
        dot_path: ``(times (M,), dots (M, 3))`` to re-interpolate the dot at
            ``t - lag``; default: the paired dots themselves at ``t_s``.
        estimate_origin_height: with tz held, also fit the height the rays start
            from (a vertical shift of every origin, under the prior
            ``origin_height_sigma_m``; 0 turns it off); reported as
            ``origin_height_m``.

    Rows with a non-finite value or a zero direction are skipped and counted.

    Raises:
        RellocError: arrays of the wrong shape or length.
    """
    start_ns = time.perf_counter_ns()
    return solve_prepared(prepare_pairs(origins, directions, dots, t_s), settings=settings,
                          fix_z_m=fix_z_m, estimate_lag=estimate_lag, dot_path=dot_path,
                          estimate_origin_height=estimate_origin_height, start_ns=start_ns)


def solve_prepared(
    pairs: PreparedPairs,
    *,
    settings: RellocConfig,
    fix_z_m: float | None = None,
    estimate_lag: bool = True,
    dot_path: tuple[ArrayLike, ArrayLike] | None = None,
    estimate_origin_height: bool = True,
    start_ns: int | None = None,
) -> RellocResult:
    """:func:`solve_relloc` on pairs already prepared (:func:`prepare_pairs`);
    ``start_ns`` (``perf_counter_ns``) is when the solve's time starts (default: now)."""
    cfg = settings
    start_ns = time.perf_counter_ns() if start_ns is None else start_ns
    n, rejected, t = len(pairs), pairs.rejected, pairs.t_s
    if n < max(cfg.min_pairs, 5):
        return _too_few(n, rejected, start_ns)
    p = pairs.cols[_DOT_ROWS].T
    lag_on = estimate_lag and t is not None and cfg.lag_max_s > cfg.lag_min_s
    path: _Path | None = None
    if lag_on and t is not None:
        if dot_path is None:
            path = _Path.build(t, p)
        else:
            pt = np.asarray(dot_path[0], dtype=np.float64).reshape(-1)
            pp = np.asarray(dot_path[1], dtype=np.float64).reshape(-1, 3)
            good = np.isfinite(pt) & np.isfinite(pp).all(1)
            path = _Path.build(pt[good], pp[good])
        lag_on = path is not None
    prob = _Problem(pairs, path, cfg.loss, math.radians(cfg.loss_scale_deg))
    base_free = [_TX, _TY, _YAW] if fix_z_m is not None else [_TX, _TY, _TZ, _YAW]
    bounds = (cfg.lag_min_s, cfg.lag_max_s)
    # A vertical pointing offset and tz move the rays alike (up or down by about the
    # same angle), so the offset is estimated only with tz held.
    pitch_max = math.radians(cfg.pitch_offset_max_deg) if fix_z_m is not None else 0.0
    if pitch_max > 0.0:
        base_free.append(_PITCH)

    probes = [
        _levenberg_marquardt(prob, x0, base_free, bounds, _PROBE_ITERATIONS,
                             pitch_max_rad=pitch_max)
        for x0 in _grid_starts(prob, fix_z_m, cfg.yaw_grid, cfg.starts)
    ]
    lead = min(probes, key=lambda f: f.cost)
    iterations = sum(f.iterations for f in probes)
    best = _levenberg_marquardt(prob, lead.x, base_free, bounds, cfg.max_iterations, lead,
                                pitch_max_rad=pitch_max)
    iterations += best.iterations - lead.iterations
    # How many error components are independent: the configured fraction, or fewer if
    # the residual is correlated over a longer time (a real arm).
    tau = _correlation_time(prob, best)
    eff = min(cfg.lag_effective_fraction, 1.0 / tau)
    if _height_on(cfg, fix_z_m, estimate_origin_height):
        # The origins' height joins once the pose is near: its prior weight needs the
        # size of the errors and their correlation time. Those of the fit without the
        # height are too large when the height is off (its error is in them), so the
        # weight is taken again from the fit with it, and the fit refined once more.
        height_free = [*base_free, _ORIGIN]
        for _ in range(2):
            prob.prior[_ORIGIN] = _prior_weight(best.angles, best.weights, tau,
                                                len(height_free), cfg,
                                                cfg.origin_height_sigma_m)
            best = _levenberg_marquardt(prob, best.x, height_free, bounds,
                                        cfg.max_iterations, pitch_max_rad=pitch_max)
            iterations += best.iterations
            tau = _correlation_time(prob, best)
        eff = min(cfg.lag_effective_fraction, 1.0 / tau)
    if lag_on:
        lag_fit = _fit_lag(prob, best, bounds, cfg, pitch_max)
        iterations += lag_fit.iterations
        # The halves count the independent errors of what the lag fit leaves: under
        # the lag-0 fit an unmodelled lag is itself a slow error and would hide
        # itself from its own confirmation.
        if _significant(best, lag_fit, cfg.lag_alpha, eff) and (
            not cfg.lag_halves or _holds_on_halves(
                best, lag_fit, max(cfg.lag_alpha, _LAG_HALF_ALPHA),
                min(cfg.lag_effective_fraction, 1.0 / _correlation_time(prob, lag_fit)))
        ):
            best = lag_fit
            if _ORIGIN in best.free:
                # The height's prior weight was taken from the fit without the lag,
                # whose errors the unmodelled lag inflated: kept as it was, the prior
                # would count that many times too much and the height's sigma would
                # shrink below what the pairs say. Taken again from the lag fit.
                prob.prior[_ORIGIN] = _prior_weight(
                    best.angles, best.weights, _correlation_time(prob, best), len(best.free),
                    cfg, cfg.origin_height_sigma_m)
                best = _levenberg_marquardt(prob, best.x, best.free, bounds, cfg.max_iterations,
                                            pitch_max_rad=pitch_max)
                iterations += best.iterations
    return _result(prob, best, cfg, rejected, iterations, start_ns)


def _too_few(n: int, rejected: int, start_ns: int) -> RellocResult:
    return RellocResult(None, math.nan, False, RellocReason.TOO_FEW_PAIRS, n, rejected, 0,
                        0.0, math.nan, math.nan, math.nan, 0.0,
                        (time.perf_counter_ns() - start_ns) / 1e6, 0)


def _height_on(cfg: RellocConfig, fix_z_m: float | None, requested: bool) -> bool:
    """Whether the origins' height is fitted: asked for, tz held (with tz free a shift
    of the origins is a shift of tz) and a prior configured."""
    return requested and fix_z_m is not None and cfg.origin_height_sigma_m > 0.0


def _prior_weight(
    angles: FloatArray, weights: FloatArray, tau: float, n_free: int, cfg: RellocConfig,
    sigma: float,
) -> float:
    """The weight ``c / sigma^2`` of a Gaussian prior of SD ``sigma`` in the units of the
    cost, ``c`` being the factor :func:`_result` turns ``H^-1`` into a covariance with
    (the error variance times the correlation time): so the cost over ``c`` is the
    negative log posterior, and a parameter the pairs do not see keeps its prior SD."""
    tau = max(tau, 1.0 / cfg.lag_effective_fraction)
    dof = max(2.0 * float(weights.sum()) / tau - n_free, 1.0)
    c = max(float((weights * angles * angles).sum()), _ANGLE_FLOOR_RAD**2) / dof
    return c / (sigma * sigma)


def refine_relloc(
    origins: ArrayLike,
    directions: ArrayLike,
    dots: ArrayLike,
    t_s: ArrayLike | None,
    start: RellocResult,
    *,
    settings: RellocConfig,
    fix_z_m: float | None = None,
    max_iterations: int = 2,
    reuse_correlation: bool = False,
    estimate_origin_height: bool = True,
) -> RellocResult:
    """A few Levenberg-Marquardt iterations from ``start`` on (new) pairs: the warm
    update of streaming relloc.

    Same inputs and frames as :func:`solve_relloc`, and the same quality checks and
    reasons, so whatever this accepts the batch rules accept. No yaw grid and no lag
    search: the lag and (with tz free) the pitch offset stay at ``start``'s values;
    the pose and, with tz held, the pitch offset are refined. ``reuse_correlation``
    takes the errors' correlation time (for the sigmas) from ``start`` instead of
    measuring it again: it changes slowly from one pair to the next. The origins'
    height (``estimate_origin_height``, with tz held) starts at ``start``'s and is
    refined with the pose.

    Raises:
        RellocError: arrays of the wrong shape or length, or ``start`` has no pose.
    """
    start_ns = time.perf_counter_ns()
    return refine_prepared(prepare_pairs(origins, directions, dots, t_s), start,
                           settings=settings, fix_z_m=fix_z_m, max_iterations=max_iterations,
                           reuse_correlation=reuse_correlation,
                           estimate_origin_height=estimate_origin_height, start_ns=start_ns)


def refine_prepared(
    pairs: PreparedPairs,
    start: RellocResult,
    *,
    settings: RellocConfig,
    fix_z_m: float | None = None,
    max_iterations: int = 2,
    reuse_correlation: bool = False,
    estimate_origin_height: bool = True,
    start_ns: int | None = None,
) -> RellocResult:
    """:func:`refine_relloc` on pairs already prepared (:func:`prepare_pairs`): what
    streaming relloc runs per update; ``start_ns`` as in :func:`solve_prepared`.

    Raises:
        RellocError: ``start`` has no pose.
    """
    cfg = settings
    start_ns = time.perf_counter_ns() if start_ns is None else start_ns
    if start.pose is None:
        raise RellocError("refine_relloc needs a start with a pose")
    if len(pairs) < max(cfg.min_pairs, 5):
        return _too_few(len(pairs), pairs.rejected, start_ns)
    t = pairs.t_s
    lag = start.lag_s
    path = _Path.build(t, pairs.cols[_DOT_ROWS].T) if lag != 0.0 and t is not None else None
    if path is None:
        lag = 0.0
    prob = _Problem(pairs, path, cfg.loss, math.radians(cfg.loss_scale_deg))
    pose = start.pose
    z = pose.tz if fix_z_m is None else fix_z_m
    x0 = np.array([pose.tx, pose.ty, z, pose.yaw, lag, start.pitch_offset_rad, 0.0])
    free = [_TX, _TY, _YAW] if fix_z_m is not None else [_TX, _TY, _TZ, _YAW]
    pitch_max = math.radians(cfg.pitch_offset_max_deg) if fix_z_m is not None else 0.0
    if pitch_max > 0.0:
        free.append(_PITCH)
    else:
        x0[_PITCH] = 0.0
    set_prior: Callable[[FloatArray, FloatArray], None] | None = None
    if _height_on(cfg, fix_z_m, estimate_origin_height):
        if math.isfinite(start.origin_height_m):
            x0[_ORIGIN] = start.origin_height_m - float(prob.O[2].sum()) / prob.n
        free.append(_ORIGIN)

        def set_prior(th: FloatArray, w: FloatArray) -> None:
            # From the errors at the start and the start's correlation time: the
            # weight a batch solve on this window would give.
            prob.prior[_ORIGIN] = _prior_weight(th, w, start.correlation_pairs, len(free),
                                                cfg, cfg.origin_height_sigma_m)
    fit = _levenberg_marquardt(prob, x0, free, (cfg.lag_min_s, cfg.lag_max_s), max_iterations,
                               pitch_max_rad=pitch_max, last_trial_cost_only=True,
                               set_prior=set_prior)
    return _result(prob, fit, cfg, pairs.rejected, fit.iterations, start_ns,
                   start.correlation_pairs if reuse_correlation else None)


def _fit_lag(
    prob: _Problem, fit0: _Fit, bounds: tuple[float, float], cfg: RellocConfig,
    pitch_max_rad: float,
) -> _Fit:
    """The joint pose-and-lag fit, started at the best lag of a scan with the lag-0 pose."""
    lags = np.linspace(bounds[0], bounds[1], _LAG_SCAN)
    x = fit0.x.copy()
    scan = []
    for lag in lags:
        x[_LAG] = lag
        scan.append(prob.cost(x, True))
    x[_LAG] = float(lags[int(np.argmin(scan))])
    return _levenberg_marquardt(prob, x, [*fit0.free, _LAG], bounds, cfg.max_iterations,
                                pitch_max_rad=pitch_max_rad)


def _correlation_time(prob: _Problem, fit: _Fit) -> float:
    """The integrated autocorrelation time of the fit's residual, in pairs (>= 1).

    ``1 + 2 sum rho_k`` over the lags before the autocorrelation first drops to zero
    (the initial positive sequence), averaged over the two tangent components, each
    weighted by the robust weights so glances do not count. The pairs are in time
    order (see :func:`prepare_pairs`; without times, in the order given).
    """
    a, b = prob.tangent_errors(fit.x)
    w = fit.weights
    n = len(a)
    e = np.vstack((a, b))
    v = w * (e - (e @ w)[:, None] / max(float(w.sum()), 1e-300))
    # Both components in one transform pair (zero-padded: no wrap-around).
    spec = np.fft.rfft(v, 2 * n, axis=1)
    ac = np.fft.irfft(spec * np.conj(spec), axis=1)[:, : n // 2]
    taus = []
    for row in ac:
        if row[0] <= 0.0:
            taus.append(1.0)
            continue
        rho = row[1:] / row[0]
        stop = np.flatnonzero(rho <= 0.0)
        k = int(stop[0]) if len(stop) else len(rho)
        taus.append(1.0 + 2.0 * float(rho[:k].sum()))
    return max(0.5 * (taus[0] + taus[1]), 1.0)


def _significant(fit0: _Fit, fit1: _Fit, alpha: float, effective_fraction: float) -> bool:
    """F-test: does the extra parameter of ``fit1`` lower the error more than fitting
    noise would, at level ``alpha``?

    Both fits are scored by the squared angles weighted with the robust weights of
    ``fit1``, so glances (weight near zero) neither hide a real effect nor fake one.
    Each pair gives two error components, but a smooth arm makes neighbouring pairs
    alike, so only ``effective_fraction`` of them count as independent.
    """
    return _f_test(fit0.angles, fit1.angles, fit1.weights, len(fit1.free), alpha,
                   effective_fraction)


def _f_test(
    th0: FloatArray, th1: FloatArray, w: FloatArray, n_free: float, alpha: float,
    effective_fraction: float,
) -> bool:
    """The F-test of :func:`_significant` on the angles ``th0`` (without the extra
    parameter) and ``th1`` (with it), weights ``w``."""
    s1 = float((w * th1**2).sum())
    s0 = float((w * th0**2).sum())
    if s1 >= s0:
        return False
    dof = effective_fraction * 2.0 * float(w.sum()) - n_free
    if dof < 1.0:
        return False
    f_stat = (s0 - s1) / max(s1 / dof, _ANGLE_FLOOR_RAD**2)
    return float(fdtrc(1.0, dof, f_stat)) < alpha


def _holds_on_halves(fit0: _Fit, fit1: _Fit, alpha: float, effective_fraction: float) -> bool:
    """Whether the extra parameter of ``fit1`` also passes the F-test on each half of
    the pairs (in time order) on its own.

    A person who trails the dot does so all the time, so a real lag lowers the error
    of both halves; a slow arm-model error that a lag happens to mimic over part of
    the window lowers one half's and not the other's.
    """
    n = len(fit1.angles)
    half = n // 2
    # Both fits were made on the whole window: each half carries about half of the
    # degrees of freedom they used.
    return all(
        _f_test(fit0.angles[part], fit1.angles[part], fit1.weights[part],
                0.5 * len(fit1.free), alpha, effective_fraction)
        for part in (slice(0, half), slice(half, n))
    )


#: The level of the halves' confirmation of a lag (at least ``lag_alpha``): the whole
#: window's test already holds a false lag to ``lag_alpha``; each half, with half the
#: pairs and, for a person with slow errors, few independent ones, only has to agree
#: (at ``lag_alpha`` itself it refused many simulated trailers' lags).
_LAG_HALF_ALPHA = 0.05
#: A lag within this of a bound of its range counts as at the bound (seconds).
_LAG_EDGE_S = 1e-3
#: A pitch offset within this of its bound counts as at the bound (radians).
_PITCH_EDGE_RAD = 1e-4


def _implausible(
    prob: _Problem, fit: _Fit, q: FloatArray, cfg: RellocConfig
) -> tuple[RellocReason, str] | None:
    """Why the fit cannot be physical, if it cannot: ``base_frame`` and
    ``human_footprint`` both stand on the floor, the person points within range, and
    a lag or pitch offset pinned at its bound means the truth lies outside the range.
    ``q`` ``(3, N)``: the vectors from each ray origin to its transformed dot."""
    x = fit.x
    tz = float(x[_TZ])
    if abs(tz) > cfg.max_abs_tz_m:
        where = "below the floor" if tz < 0.0 else "above the floor"
        return RellocReason.IMPLAUSIBLE_POSE, (
            f"tz {tz:.2f} m: the turret frame {abs(tz):.2f} m {where} "
            f"(at most {cfg.max_abs_tz_m} m)")
    dots = q + prob.O
    far = _p95(np.hypot(dots[0], dots[1]))
    if far > cfg.max_range_m:
        return RellocReason.IMPLAUSIBLE_POSE, (
            f"the fitted dots lie up to {far:.1f} m from the person "
            f"(pointing range {cfg.max_range_m} m)")
    if _LAG in fit.free and cfg.lag_max_s > cfg.lag_min_s and (
        x[_LAG] <= cfg.lag_min_s + _LAG_EDGE_S or x[_LAG] >= cfg.lag_max_s - _LAG_EDGE_S
    ):
        return RellocReason.AT_LIMIT, (
            f"lag {x[_LAG]:.3f} s at the edge of [{cfg.lag_min_s}, {cfg.lag_max_s}] s")
    pitch_max = math.radians(cfg.pitch_offset_max_deg)
    if _PITCH in fit.free and abs(float(x[_PITCH])) >= pitch_max - _PITCH_EDGE_RAD:
        return RellocReason.AT_LIMIT, (
            f"pitch offset {math.degrees(x[_PITCH]):.1f} deg at the edge of "
            f"+-{cfg.pitch_offset_max_deg} deg")
    return None


def _result(
    prob: _Problem, fit: _Fit, cfg: RellocConfig, rejected: int, iterations: int,
    start_ns: int, correlation_pairs: float | None = None,
) -> RellocResult:
    x = fit.x
    th = fit.angles
    residual_deg = math.degrees(float(th.sum()) / len(th))
    free = fit.free
    h = fit.h
    sig = {j: math.nan for j in (_TX, _TY, _YAW, _ORIGIN)}
    measured = math.nan
    # h is symmetric (positive semi-definite): its eigenvalues give both the condition
    # number and the inverse, in one LAPACK call.
    degenerate = not bool(np.isfinite(h).all())
    if not degenerate:
        lam, vec = np.linalg.eigh(h)
        mag = np.abs(lam)
        degenerate = not float(mag.min()) * _MAX_CONDITION >= float(mag.max())
    if not degenerate:
        # The Gauss-Newton covariance s2 H^-1 counts every error component as
        # independent; the arm's errors are correlated over tau pairs, so there are
        # only 1/tau as many independent ones and the variance is tau times larger.
        # tau is at least 1/lag_effective_fraction, the count the F-tests use.
        w = fit.weights
        measured = _correlation_time(prob, fit) if correlation_pairs is None else correlation_pairs
        tau = max(measured, 1.0 / cfg.lag_effective_fraction)
        dof = max(2.0 * float(w.sum()) / tau - len(free), 1.0)
        s2 = float((w * th * th).sum()) / tau / dof
        # The diagonal of s2 tau H^-1 = s2 tau V diag(1/lam) V^T.
        var = s2 * tau * ((vec * vec) @ (1.0 / lam))
        for j in sig:
            if j in free:
                sig[j] = math.sqrt(max(float(var[free.index(j)]), 0.0))
        # What no number of pairs reduces: the rays meet where the person's shoulder
        # and posture put them, not exactly on the vertical through the eyes.
        for j in (_TX, _TY):
            sig[j] = math.hypot(sig[j], cfg.body_sigma_m)
    q = prob.q_vectors(x)
    span = _span_deg(q)
    detail = ""
    implausible = None if degenerate else _implausible(prob, fit, q, cfg)
    if degenerate or span < cfg.min_span_deg:
        reason = RellocReason.DEGENERATE_GEOMETRY
        detail = f"span {span:.1f} deg (minimum {cfg.min_span_deg} deg)"
    elif residual_deg >= cfg.threshold_deg:
        reason = RellocReason.RESIDUAL_TOO_HIGH
        detail = f"residual {residual_deg:.2f} deg (threshold {cfg.threshold_deg} deg)"
    elif implausible is not None:
        reason, detail = implausible
    elif max(sig[_TX], sig[_TY]) > cfg.max_sigma_m:
        reason = RellocReason.TOO_UNCERTAIN
        detail = (f"sigma tx {sig[_TX]:.2f} m, ty {sig[_TY]:.2f} m "
                  f"(at most {cfg.max_sigma_m} m)")
    else:
        reason = RellocReason.ACCEPTED
    pose = Pose4(float(x[_TX]), float(x[_TY]), float(x[_TZ]), wrap_angle(float(x[_YAW])))
    n_out = int((th > math.radians(cfg.outlier_deg)).sum())
    return RellocResult(
        pose=pose,
        residual_deg=residual_deg,
        accepted=reason is RellocReason.ACCEPTED,
        reason=reason,
        n_pairs=prob.n,
        n_rejected=rejected,
        n_outliers=n_out,
        lag_s=float(x[_LAG]),
        sigma_tx_m=sig[_TX],
        sigma_ty_m=sig[_TY],
        sigma_yaw_rad=sig[_YAW],
        span_deg=span,
        solve_ms=(time.perf_counter_ns() - start_ns) / 1e6,
        iterations=iterations,
        pitch_offset_rad=float(x[_PITCH]),
        detail=detail,
        correlation_pairs=measured if math.isfinite(measured) else 1.0,
        origin_height_m=float(prob.O[2].sum()) / prob.n + float(x[_ORIGIN]),
        sigma_origin_height_m=sig[_ORIGIN],
    )


def submit_solve(
    origins: ArrayLike,
    directions: ArrayLike,
    dots: ArrayLike,
    t_s: ArrayLike | None = None,
    *,
    settings: RellocConfig,
    fix_z_m: float | None = None,
    estimate_lag: bool = True,
    dot_path: tuple[ArrayLike, ArrayLike] | None = None,
    executor: Executor | None = None,
    estimate_origin_height: bool = True,
) -> asyncio.Future[RellocResult]:
    """Start :func:`solve_relloc` in ``executor`` (default: the loop's) and return its future.

    Must be called from the running event loop. The arrays are copied first, so the
    caller may keep filling its buffers while the solve runs.
    """
    loop = asyncio.get_running_loop()
    fn: Callable[[], RellocResult] = functools.partial(
        solve_relloc,
        np.array(origins, dtype=np.float64),
        np.array(directions, dtype=np.float64),
        np.array(dots, dtype=np.float64),
        None if t_s is None else np.array(t_s, dtype=np.float64),
        settings=settings,
        fix_z_m=fix_z_m,
        estimate_lag=estimate_lag,
        dot_path=None if dot_path is None else (np.array(dot_path[0]), np.array(dot_path[1])),
        estimate_origin_height=estimate_origin_height,
    )
    return loop.run_in_executor(executor, fn)
