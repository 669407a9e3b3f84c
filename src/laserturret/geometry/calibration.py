"""Calibration from observations: the turret from floor marks, the bracelet's mounting
from two static poses (pure).

The thesis set the turret's zero and height by hand (3.3.2). Here the user steers the
dot onto marks at known floor positions in ``base_frame`` and the joint angles that put
it there are recorded. Those are the angles *as commanded* under the current
calibration; the turret really sits at ``commanded + offset`` on each joint. The fit
finds the two joint offsets, the height ``H`` of the tilt axis and (offset model) the
beam offset ``T`` that best explain the marks, by least squares on the difference
between the recorded joint angles and those that would hit each mark (aiming errors,
a servo tick or the user's eye, are about equal in angle; on the floor they grow
steeply with distance). The residual reported per mark is on the floor: the distance
between the mark and where the fitted turret puts the dot.

On the floor the beam of :mod:`laserturret.geometry.turret` lands at distance
``r = T / cos t + H tan t`` from the pan axis, in the direction of the pan angle; with
marks at three or more different distances ``H``, ``T`` and the tilt offset separate
(one ``tan``, one ``sec`` and a shift of ``t``), but only weakly: over the usual tilts
(40 to 80 deg) ``sec`` and ``tan`` are nearly proportional, so a tick of aiming error
moves ``H`` and ``T`` by centimetres. ``T`` is a ruler measurement on the turret; fit it
only with many marks spread from near to far, and read the standard errors. Pan offset
is a rotation of every mark about the pan axis, so any mark off the axis fixes it.

A fit whose worst mark lies farther than ``max_residual_m`` from its prediction is
refused; with four or more marks each is left out in turn, and a mark whose removal
makes the rest agree is named as the one that disagrees.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares  # type: ignore[import-untyped]  # no stubs

from laserturret.errors import GeometryError
from laserturret.geometry.frames import quat_conjugate, quat_from_matrix, quat_rotate

FloatArray = NDArray[np.float64]

#: The fewest marks a fit accepts (six equations for at most four unknowns).
MIN_MARKS = 3
#: Default acceptance: each mark within 3 cm of where the fitted turret puts the dot
#: (a dot is ~5 mm wide; a user aims within about a centimetre).
MAX_RESIDUAL_M = 0.03
#: Aiming error per joint for the standard errors: a user centring a dot by eye does
#: about as well as one MX-64 tick (0.09 deg) at a couple of metres.
AIM_SIGMA_RAD = math.radians(0.1)
#: Relative singular value below which the marks cannot separate the unknowns.
RANK_TOL = 1e-7
#: Bounds on the fitted offsets (a zero more than 20 deg off is a mounting error).
MAX_OFFSET_RAD = math.radians(20.0)
#: Starting tilt offsets of the solver (radians): some starts settle in a false minimum.
TILT_STARTS_RAD = (0.0, math.radians(-8.0), math.radians(8.0))
#: Bounds on the fitted height (metres).
HEIGHT_RANGE_M = (0.02, 3.0)


class CalibrationError(GeometryError):
    """The marks do not determine a calibration, or disagree with every one."""

    def __init__(self, message: str, disagreeing: Sequence[str] = ()) -> None:
        super().__init__(message)
        self.disagreeing = tuple(disagreeing)


@dataclass(frozen=True, slots=True)
class Aim:
    """The dot put on mark ``name`` at floor point ``(x_m, y_m)`` of ``base_frame``,
    with the joints commanded to ``pan_rad``/``tilt_rad`` under the current calibration."""

    name: str
    x_m: float
    y_m: float
    pan_rad: float
    tilt_rad: float


@dataclass(frozen=True, slots=True)
class TurretFit:
    """The fitted calibration.

    ``pan_offset_rad``/``tilt_offset_rad``: true joint angle minus commanded one;
    ``height_m``/``offset_m``: the turret's ``H`` and ``T``; ``residuals_m``: floor
    distance between each mark and the fitted dot, in the order of the aims.
    """

    pan_offset_rad: float
    tilt_offset_rad: float
    height_m: float
    offset_m: float
    residuals_m: tuple[float, ...]
    names: tuple[str, ...]
    sigmas: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    """Standard errors of the four values for the ``aim_sigma_rad`` given to the fit
    (0 for a value held fixed)."""

    @property
    def rms_m(self) -> float:
        """Root mean square of the residuals."""
        return math.sqrt(sum(r * r for r in self.residuals_m) / len(self.residuals_m))

    @property
    def max_residual_m(self) -> float:
        """The worst mark's residual."""
        return max(self.residuals_m)


def floor_hits(pan_rad: FloatArray, tilt_rad: FloatArray, height_m: float,
               offset_m: float) -> FloatArray:
    """Floor points ``(N, 2)`` of the beam for true joint angles (see the module)."""
    r = offset_m / np.cos(tilt_rad) + height_m * np.tan(tilt_rad)
    return np.stack([r * np.cos(pan_rad), r * np.sin(pan_rad)], axis=-1)


def aim_angles(x_m: FloatArray, y_m: FloatArray, height_m: float,
               offset_m: float) -> tuple[FloatArray, FloatArray]:
    """True joint angles that put the beam on floor points (the turret's exact inverse)."""
    l_m = np.hypot(x_m, y_m)
    d_m = np.hypot(l_m, height_m)
    tilt = np.arctan2(-height_m, l_m) + np.arccos(np.clip(offset_m / d_m, -1.0, 1.0))
    return np.arctan2(y_m, x_m), tilt


def _wrap(a: FloatArray) -> FloatArray:
    return np.asarray((a + np.pi) % (2.0 * np.pi) - np.pi)


def _solve(aims: Sequence[Aim], height_m: float, offset_m: float,
           fit_offset: bool) -> tuple[TurretFit, FloatArray]:
    pan = np.array([a.pan_rad for a in aims])
    tilt = np.array([a.tilt_rad for a in aims])
    marks = np.array([(a.x_m, a.y_m) for a in aims])

    def unpack(p: FloatArray) -> tuple[float, float, float, float]:
        return float(p[0]), float(p[1]), float(p[2]), float(p[3]) if fit_offset else offset_m

    # In joint angles, not on the floor: far marks would otherwise dominate the fit.
    def residuals(p: FloatArray) -> FloatArray:
        d_pan, d_tilt, h, t = unpack(p)
        want_pan, want_tilt = aim_angles(marks[:, 0], marks[:, 1], h, t)
        return np.concatenate([_wrap(pan + d_pan - want_pan), tilt + d_tilt - want_tilt])

    lo = [-MAX_OFFSET_RAD, -MAX_OFFSET_RAD, HEIGHT_RANGE_M[0]] + ([0.0] if fit_offset else [])
    hi = [MAX_OFFSET_RAD, MAX_OFFSET_RAD, HEIGHT_RANGE_M[1]] + ([0.5] if fit_offset else [])
    best = None
    for d_tilt0 in TILT_STARTS_RAD:
        x0 = [0.0, d_tilt0, height_m] + ([min(offset_m, 0.5)] if fit_offset else [])
        x0 = [min(max(v, a), b) for v, a, b in zip(x0, lo, hi, strict=True)]
        sol = least_squares(residuals, x0, bounds=(lo, hi), x_scale="jac", xtol=1e-12,
                            ftol=1e-12, gtol=1e-12)
        if best is None or sol.cost < best.cost:
            best = sol
    assert best is not None
    d_pan, d_tilt, h, t = unpack(best.x)
    if np.max(tilt + d_tilt) >= math.pi / 2:
        raise CalibrationError("a recorded tilt points the beam at or above the horizon")
    per_mark = np.hypot(*(floor_hits(pan + d_pan, tilt + d_tilt, h, t) - marks).T)
    fit = TurretFit(d_pan, d_tilt, h, t, tuple(float(r) for r in per_mark),
                    tuple(a.name for a in aims))
    return fit, np.asarray(best.jac, dtype=np.float64)


def fit_turret(aims: Sequence[Aim], *, height_m: float, offset_m: float, fit_offset: bool,
               max_residual_m: float = MAX_RESIDUAL_M,
               aim_sigma_rad: float = AIM_SIGMA_RAD) -> TurretFit:
    """The calibration that best explains ``aims``.

    Args:
        aims: at least :data:`MIN_MARKS` marks with the joint angles that hit them.
        height_m, offset_m: the current ``H`` and ``T`` (the starting point; ``T`` is
            kept as given unless ``fit_offset``).
        fit_offset: also fit ``T`` (the offset model; needs marks at three distances).
        max_residual_m: refuse the fit if any mark is farther than this.
        aim_sigma_rad: the aiming error per joint, for the reported standard errors.

    Raises:
        CalibrationError: too few marks, marks that cannot separate the unknowns (all at
            one distance), or a mark farther than ``max_residual_m`` from the fit; the
            error's ``disagreeing`` names the marks at fault.
    """
    if len(aims) < MIN_MARKS:
        raise CalibrationError(f"need at least {MIN_MARKS} marks, got {len(aims)}")
    values = [v for a in aims for v in (a.x_m, a.y_m, a.pan_rad, a.tilt_rad)]
    if not all(math.isfinite(v) for v in values):
        raise CalibrationError("a mark or joint angle is not finite")
    fit, jac = _solve(aims, height_m, offset_m, fit_offset)
    s = np.linalg.svd(jac, compute_uv=False)
    if s[-1] <= RANK_TOL * s[0]:
        raise CalibrationError(
            "the marks cannot separate height, tilt offset"
            + (" and beam offset" if fit_offset else "")
            + ": put them at different distances from the turret (near, middle, far)")
    if fit.max_residual_m <= max_residual_m:
        cov = np.linalg.inv(jac.T @ jac) * aim_sigma_rad**2
        sd = [float(math.sqrt(max(c, 0.0))) for c in np.diag(cov)] + [0.0]
        return dataclasses.replace(fit, sigmas=(sd[0], sd[1], sd[2], sd[3]))
    bad = _disagreeing(aims, fit, height_m, offset_m, fit_offset, max_residual_m)
    worst = ", ".join(f"{n} {r * 1000:.0f} mm" for n, r in
                      sorted(zip(fit.names, fit.residuals_m, strict=True),
                             key=lambda nr: -nr[1]) if r > max_residual_m)
    raise CalibrationError(
        f"marks disagree: {', '.join(bad)} (residuals above {max_residual_m * 1000:.0f} mm: "
        f"{worst}); check their measured positions and aim again", bad)


def _disagreeing(aims: Sequence[Aim], fit: TurretFit, height_m: float, offset_m: float,
                 fit_offset: bool, max_residual_m: float) -> list[str]:
    """The marks at fault: the one whose removal makes the rest agree, else the worst."""
    if len(aims) > MIN_MARKS:
        culprits = []
        for i in range(len(aims)):
            rest = [a for j, a in enumerate(aims) if j != i]
            refit, _ = _solve(rest, height_m, offset_m, fit_offset)
            if refit.max_residual_m <= max_residual_m:
                culprits.append(aims[i].name)
        if len(culprits) == 1:
            return culprits
    return [n for n, r in zip(fit.names, fit.residuals_m, strict=True) if r > max_residual_m]


def corrected_zero_offset_deg(zero_offset_deg: float, direction: int,
                              joint_offset_rad: float) -> float:
    """The ``zero_offset_deg`` after the fit (servo angle = zero + direction * joint).

    Commanded angle ``j`` reached the true angle ``j + d``: the servo angle at true
    joint zero is ``zero - direction * d``.
    """
    return zero_offset_deg - direction * math.degrees(joint_offset_rad)


# --- IMU mounting from two static poses (docs/imu.md) ----------------------------------

#: A measured "up" this far from the configured mounting's prediction means it is wrong
#: (a strap sits a few degrees off; a wrong mounting is off by a multiple of 90 deg).
MOUNT_TOLERANCE_RAD = math.radians(20.0)


@dataclass(frozen=True, slots=True)
class MountCheck:
    """The static-pose check of the bracelet's mounting.

    ``*_error_rad``: angle between the measured world "up" in sensor axes and the one
    the configured ``imu_mount_quat``/``arm_axis`` predict, arm hanging and arm forward
    (palm down). ``suggested_quat`` (x, y, z, w) is the mounting the poses imply, for
    ``arm_axis = (1, 0, 0)``.
    """

    hanging_error_rad: float
    forward_error_rad: float
    suggested_quat: tuple[float, float, float, float]

    @property
    def ok(self) -> bool:
        """Both poses agree with the configuration."""
        return max(self.hanging_error_rad, self.forward_error_rad) <= MOUNT_TOLERANCE_RAD


def up_in_sensor(q_world_sensor: ArrayLike) -> FloatArray:
    """World +z in sensor axes for a fusion orientation (x, y, z, w)."""
    return np.asarray(quat_rotate(quat_conjugate(q_world_sensor), [0.0, 0.0, 1.0]))


def _angle(a: FloatArray, b: FloatArray) -> float:
    # atan2 of sine and cosine: acos loses half the digits near 0.
    return math.atan2(float(np.linalg.norm(np.cross(a, b))), float(np.dot(a, b)))


def check_mount(up_hanging_s: ArrayLike, up_forward_s: ArrayLike, mount_quat: ArrayLike,
                arm_axis: ArrayLike) -> MountCheck:
    """Compare two static poses with the configured mounting (docs/imu.md).

    Args:
        up_hanging_s: world up in sensor axes, arm hanging straight down.
        up_forward_s: the same, arm straight forward, palm down.
        mount_quat: ``imu_mount_quat`` (arm frame -> sensor frame), x, y, z, w.
        arm_axis: ``arm_axis`` in the arm frame.

    Raises:
        CalibrationError: the two poses are (nearly) parallel: the arm did not move.
    """
    hang = np.asarray(up_hanging_s, dtype=np.float64)
    fwd = np.asarray(up_forward_s, dtype=np.float64)
    axis = np.asarray(arm_axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    expect_hang = -np.asarray(quat_rotate(mount_quat, axis))
    expect_fwd = np.asarray(quat_rotate(mount_quat, [0.0, 0.0, 1.0]))
    a = -hang / np.linalg.norm(hang)
    z = fwd - np.dot(fwd, a) * a
    if np.linalg.norm(z) < math.sin(math.radians(30.0)) * np.linalg.norm(fwd):
        raise CalibrationError("the two poses look alike: hang the arm straight down for "
                               "the first and hold it straight forward for the second")
    z = z / np.linalg.norm(z)
    y = np.cross(z, a)
    q = quat_from_matrix(np.column_stack([a, y, z]))
    suggested = tuple(float(c) for c in (q if q[3] >= 0.0 else -q))
    return MountCheck(_angle(hang, expect_hang), _angle(fwd, expect_fwd),
                      (suggested[0], suggested[1], suggested[2], suggested[3]))
