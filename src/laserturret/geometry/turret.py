"""Pan-tilt turret kinematics, both models of thesis 1.1, in ``base_frame``.

Frames and joint convention
---------------------------
``base_frame``: x forward, y left, z up, origin on the floor under the pan axis.
The tilt axis lies on the pan axis at height ``H`` (``height_m``; for the offset
model the sum of both flange heights, listing B.1 ``dz_to_motor_1_flange +
dz_to_motor_2_flange``).

* ``pan_rad`` turns about +z; 0 points the beam's vertical plane along +x, +pi/2
  along +y (listing B.1: ``pan_link`` is ``base_link`` yawed by ``pan``).
* ``tilt_rad`` = 0 sends the beam straight down, pi/2 horizontal, positive tilt
  lifts the beam forward. This is exactly the ``tilt`` argument of listing B.1's
  ``publish_tf_tree`` and the value listing B.2 returns; listing B.4 sends
  ``tilt - pi/2`` to the tilt motor (0 = horizontal, negative = down) and B.5
  negates it for servo 2.

Beam, from composing the transforms of listing B.1 (``tilt_link`` turns the tilt
axis onto -y, ``laser_pointer_link`` rotates by ``tilt - pi/2`` about it, the laser
sits 0.075 m along that arm and points 90 degrees off it)::

    direction = (sin t cos p, sin t sin p, -cos t)
    origin    = (T cos t cos p, T cos t sin p, H + T sin t)

with ``T = offset_m``. The arm from the tilt axis to the beam origin, ``T (cos t,
sin t)`` in the pan plane, is perpendicular to the beam, so the beam is a tangent
to the circle of radius ``T`` around the tilt axis and its origin moves with tilt.
The ``coaxial`` model (thesis 1.1.1) is the same with ``T = 0``: the beam passes
through the tilt axis.

Exact inverse kinematics
------------------------
The beam lies in the pan plane, so ``pan = atan2(y, x)`` (eq. 1.10/1.11). In that
plane the target is ``(L, w) = (hypot(x, y), z - H)`` seen from the tilt axis, at
distance ``D = hypot(L, w)`` (eq. 1.13). The beam must be the tangent from the
target to the offset circle: the triangle axis - beam origin - target has its right
angle at the beam origin, hypotenuse ``D`` and leg ``T``, so the arm makes the angle
``acos(T / D)`` with the line to the target, and::

    tilt = atan2(w, L) + acos(T / D) = tilt1 - asin(T / D)

with ``tilt1 = atan2(L, H - z)`` (eq. 1.14). The beam then runs ``sqrt(D^2 - T^2)``
from its origin to the target. The thesis' ``tilt2 = atan(D / T)`` (eq. 1.15,
listing B.2) amounts to ``tilt1 - atan(T / D)``: it puts the right angle at the tilt
axis instead of at the beam origin. For ``T = 0`` both reduce to eq. 1.8.

A target is unreachable (a typed :class:`Unreachable`, or
:class:`TurretUnreachableError` from :meth:`Turret.inverse`) when it is not finite,
farther than ``max_range_m`` from the pan axis, not farther than ``T`` from the tilt
axis, needs a beam that is level or points up, lies outside the joint limits, or
(for :meth:`Turret.inverse_on_plane`) sits on a plane the beam would meet from
behind. NaN never comes out of the scalar calls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from laserturret.errors import UnreachableError
from laserturret.geometry.frames import wrap_angle
from laserturret.geometry.planes import FLOOR, Plane, intersect_ray_plane, ray_plane_parameter

FloatArray = NDArray[np.float64]

ServoName = Literal["ax12", "mx64"]

#: A beam with cos(tilt) at or below this is treated as level: its floor hit would
#: lie farther than 1e9 * H away, far beyond any configurable range.
HORIZON_EPS = 1e-9

#: Targets closer than this (metres) to the offset circle are refused: the tangent
#: length sqrt(D^2 - T^2) would be below ~1e-4 m and the tilt ill-conditioned.
CIRCLE_EPS_M = 1e-9

#: Rounding slack at the joint limits (radians): a target computed from a joint
#: exactly at its limit must come back reachable; the result is clamped onto it.
LIMIT_TOL_RAD = 1e-12

#: A target this far (metres) from the plane it is claimed to lie on is refused.
ON_PLANE_TOL_M = 1e-6


class UnreachableReason(IntEnum):
    """Why the turret cannot put its dot on a target (0 is kept for "reachable")."""

    NON_FINITE = 1
    BEYOND_RANGE = 2
    INSIDE_OFFSET_CIRCLE = 3
    ABOVE_HORIZON = 4
    JOINT_LIMIT = 5
    BEHIND_PLANE = 6


class TurretUnreachableError(UnreachableError):
    """The target cannot be hit; ``reason`` says why."""

    def __init__(self, reason: UnreachableReason, detail: str) -> None:
        super().__init__(f"{reason.name.lower()}: {detail}")
        self.reason = reason
        self.detail = detail


@dataclass(frozen=True, slots=True)
class JointAngles:
    """Turret joint angles (radians), convention in the module docstring."""

    pan_rad: float
    tilt_rad: float


@dataclass(frozen=True, slots=True)
class Unreachable:
    """The typed "no solution" answer of :meth:`Turret.solve`."""

    reason: UnreachableReason
    detail: str

    def error(self) -> TurretUnreachableError:
        """This answer as an exception."""
        return TurretUnreachableError(self.reason, self.detail)


@dataclass(frozen=True, slots=True)
class Beam:
    """The laser beam in ``base_frame``: ``origin`` (metres) and unit ``direction``."""

    origin: FloatArray
    direction: FloatArray


@dataclass(frozen=True, slots=True)
class JointLimits:
    """Inclusive joint ranges (radians)."""

    pan_min_rad: float
    pan_max_rad: float
    tilt_min_rad: float
    tilt_max_rad: float

    def contains(self, pan_rad: float, tilt_rad: float) -> bool:
        """Whether both angles lie within their ranges."""
        return (
            self.pan_min_rad <= pan_rad <= self.pan_max_rad
            and self.tilt_min_rad <= tilt_rad <= self.tilt_max_rad
        )

    def admit(self, pan_rad: float, tilt_rad: float) -> JointAngles | None:
        """The angles, clamped onto the limits if within :data:`LIMIT_TOL_RAD` past them.

        ``None`` when they lie farther outside.
        """
        tol = LIMIT_TOL_RAD
        if not (
            self.pan_min_rad - tol <= pan_rad <= self.pan_max_rad + tol
            and self.tilt_min_rad - tol <= tilt_rad <= self.tilt_max_rad + tol
        ):
            return None
        return JointAngles(
            min(max(pan_rad, self.pan_min_rad), self.pan_max_rad),
            min(max(tilt_rad, self.tilt_min_rad), self.tilt_max_rad),
        )


@dataclass(frozen=True, slots=True)
class IkBatch:
    """Inverse kinematics of ``N`` targets.

    ``reason`` is 0 where the target is reachable, else an
    :class:`UnreachableReason` value; ``pan_rad`` and ``tilt_rad`` are NaN exactly
    where ``reason != 0``, so an unchecked use fails loudly instead of aiming
    somewhere. Use :attr:`reachable` or :meth:`require_all`.
    """

    pan_rad: FloatArray
    tilt_rad: FloatArray
    reason: NDArray[np.int8]

    @property
    def reachable(self) -> NDArray[np.bool_]:
        """Mask of the reachable targets."""
        return np.asarray(self.reason == 0)

    def require_all(self) -> tuple[FloatArray, FloatArray]:
        """``(pan_rad, tilt_rad)`` when every target is reachable.

        Raises:
            TurretUnreachableError: for the first unreachable target.
        """
        bad = np.flatnonzero(self.reason)
        if bad.size:
            i = int(bad[0])
            reason = UnreachableReason(int(self.reason[i]))
            raise TurretUnreachableError(reason, f"target {i} of {self.reason.size}")
        return self.pan_rad, self.tilt_rad


@dataclass(frozen=True, slots=True)
class ServoResolution:
    """Position resolution of a Dynamixel model in joint mode."""

    name: ServoName
    steps: int
    span_deg: float

    @property
    def step_rad(self) -> float:
        """One position step, radians."""
        return math.radians(self.span_deg) / self.steps


#: AX-12 (thesis 2.1.2, 0.29 deg) and MX-64 (thesis 2.2.2, 0.088 deg).
SERVOS: dict[ServoName, ServoResolution] = {
    "ax12": ServoResolution("ax12", 1024, 300.0),
    "mx64": ServoResolution("mx64", 4096, 360.0),
}


@dataclass(frozen=True, slots=True)
class QuantizedJoints:
    """Joint commands on the servo grid: step counts from each joint's zero, and angles."""

    pan_steps: int
    tilt_steps: int
    pan_rad: float
    tilt_rad: float

    @property
    def joints(self) -> JointAngles:
        """The quantized angles."""
        return JointAngles(self.pan_rad, self.tilt_rad)


@dataclass(frozen=True, slots=True)
class StepDisplacement:
    """How far (metres) the dot moves on its plane for one servo step of each joint."""

    pan_m: float
    tilt_m: float

    @property
    def max_m(self) -> float:
        """The larger of the two."""
        return max(self.pan_m, self.tilt_m)


class Turret:
    """One pan-tilt turret: forward and inverse kinematics, quantization.

    All positions are in ``base_frame`` (metres), angles in radians, convention in
    the module docstring. Instances are immutable and cheap to share.
    """

    __slots__ = ("height_m", "limits", "max_range_m", "model", "offset_m", "servo", "wall")

    def __init__(
        self,
        *,
        height_m: float,
        offset_m: float = 0.0,
        limits: JointLimits | None = None,
        max_range_m: float = 7.0,
        servo: ServoName = "mx64",
        wall: Plane | None = None,
    ) -> None:
        """A turret with tilt axis at ``height_m`` and beam offset ``offset_m``.

        ``offset_m = 0`` is the coaxial model. ``limits`` defaults to pan within
        +-pi and tilt within [0, pi/2).

        Raises:
            ValueError: a non-positive height, a negative offset, an offset not
                below the height, or a non-positive range.
        """
        if not height_m > 0.0:
            raise ValueError("height_m must be positive")
        if not 0.0 <= offset_m < height_m:
            raise ValueError("offset_m must lie in [0, height_m)")
        if not max_range_m > 0.0:
            raise ValueError("max_range_m must be positive")
        self.height_m = float(height_m)
        self.offset_m = float(offset_m)
        self.model: Literal["coaxial", "offset"] = "offset" if offset_m > 0.0 else "coaxial"
        self.limits = limits or JointLimits(-math.pi, math.pi, 0.0, math.pi / 2)
        self.max_range_m = float(max_range_m)
        self.servo = SERVOS[servo]
        self.wall = wall

    # --- forward kinematics -------------------------------------------------------

    def beam(self, joints: JointAngles) -> Beam:
        """The beam for ``joints`` (no limit check: this is where the beam would be)."""
        cp, sp = math.cos(joints.pan_rad), math.sin(joints.pan_rad)
        ct, st = math.cos(joints.tilt_rad), math.sin(joints.tilt_rad)
        t = self.offset_m
        return Beam(
            np.array([t * ct * cp, t * ct * sp, self.height_m + t * st]),
            np.array([st * cp, st * sp, -ct]),
        )

    def beam_batch(
        self, pan_rad: FloatArray, tilt_rad: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Beam origins and unit directions, each ``(N, 3)``, for ``(N,)`` joint arrays."""
        cp, sp = np.cos(pan_rad), np.sin(pan_rad)
        ct, st = np.cos(tilt_rad), np.sin(tilt_rad)
        t = self.offset_m
        origin = np.stack([t * ct * cp, t * ct * sp, self.height_m + t * st], axis=-1)
        direction = np.stack([st * cp, st * sp, -ct], axis=-1)
        return origin, direction

    def hit(self, joints: JointAngles, plane: Plane = FLOOR) -> FloatArray | None:
        """Where the beam meets ``plane`` in front of its origin, or ``None``."""
        b = self.beam(joints)
        return intersect_ray_plane(b.origin, b.direction, plane)

    def hit_batch(
        self, pan_rad: FloatArray, tilt_rad: FloatArray, plane: Plane = FLOOR
    ) -> FloatArray:
        """Hit points ``(N, 3)``; rows are NaN where the beam misses ``plane`` in front."""
        origin, direction = self.beam_batch(pan_rad, tilt_rad)
        s = ray_plane_parameter(origin, direction, plane)
        s = np.where(s > 0.0, s, np.nan)
        return np.asarray(origin + s[:, None] * direction, dtype=np.float64)

    # --- inverse kinematics -------------------------------------------------------

    def solve(self, target: tuple[float, float, float] | FloatArray) -> JointAngles | Unreachable:
        """Joint angles that put the dot on ``target`` (metres), or why not.

        Pure ``math`` on floats: this is the per-tick path.
        """
        x, y, z = float(target[0]), float(target[1]), float(target[2])
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            return Unreachable(UnreachableReason.NON_FINITE, f"target {(x, y, z)}")
        l_m = math.hypot(x, y)
        if l_m > self.max_range_m:
            return Unreachable(
                UnreachableReason.BEYOND_RANGE,
                f"{l_m:.3f} m from the pan axis, range {self.max_range_m:.3f} m",
            )
        w_m = z - self.height_m
        d_m = math.hypot(l_m, w_m)
        t = self.offset_m
        if d_m <= t + CIRCLE_EPS_M:
            return Unreachable(
                UnreachableReason.INSIDE_OFFSET_CIRCLE,
                f"{d_m:.4f} m from the tilt axis, beam offset {t:.4f} m",
            )
        arm = math.acos(t / d_m)
        pan = math.atan2(y, x)
        tilt = math.atan2(w_m, l_m) + arm
        if math.cos(tilt) <= HORIZON_EPS:
            return Unreachable(
                UnreachableReason.ABOVE_HORIZON,
                f"needs tilt {math.degrees(tilt):.2f} deg, the beam would not point down",
            )
        lim = self.limits
        joints = lim.admit(pan, tilt)
        if joints is not None:
            return joints
        # The same dot seen with the pan turned half a turn: the target is behind
        # the beam plane's zero, tilt goes the other way (only useful with negative
        # tilt limits).
        pan_alt = wrap_angle(pan + math.pi)
        tilt_alt = math.atan2(w_m, -l_m) + arm
        if math.cos(tilt_alt) > HORIZON_EPS:
            joints = lim.admit(pan_alt, tilt_alt)
            if joints is not None:
                return joints
        return Unreachable(
            UnreachableReason.JOINT_LIMIT,
            f"needs pan {math.degrees(pan):.2f} deg, tilt {math.degrees(tilt):.2f} deg",
        )

    def inverse(self, target: tuple[float, float, float] | FloatArray) -> JointAngles:
        """Joint angles that put the dot on ``target``.

        Raises:
            TurretUnreachableError: with the reason.
        """
        result = self.solve(target)
        if isinstance(result, Unreachable):
            raise result.error()
        return result

    def inverse_on_plane(
        self, target: tuple[float, float, float] | FloatArray, plane: Plane
    ) -> JointAngles:
        """Joint angles for a ``target`` that lies on ``plane`` (floor, height z, wall).

        Raises:
            ValueError: ``target`` is more than :data:`ON_PLANE_TOL_M` off ``plane``.
            TurretUnreachableError: unreachable, or ``BEHIND_PLANE`` when the beam
                would meet the plane from its back (the side its normal points away
                from).
        """
        p = np.asarray(target, dtype=np.float64)
        n = np.asarray(plane.normal)
        off = float((p - np.asarray(plane.point)) @ n)
        if not abs(off) <= ON_PLANE_TOL_M:
            raise ValueError(f"target is {off:.6f} m off the plane")
        joints = self.inverse(p)
        if float(self.beam(joints).direction @ n) >= 0.0:
            raise TurretUnreachableError(
                UnreachableReason.BEHIND_PLANE, "the beam would meet the plane from behind"
            )
        return joints

    def inverse_batch(self, targets: FloatArray) -> IkBatch:
        """Inverse kinematics of ``(N, 3)`` targets, same rules as :meth:`solve`."""
        p = np.asarray(targets, dtype=np.float64)
        x, y, z = p[:, 0], p[:, 1], p[:, 2]
        reason = np.zeros(p.shape[0], dtype=np.int8)
        finite = np.isfinite(p).all(axis=1)
        reason[~finite] = UnreachableReason.NON_FINITE
        with np.errstate(invalid="ignore", divide="ignore"):
            l_m = np.hypot(x, y)
            w_m = z - self.height_m
            d_m = np.hypot(l_m, w_m)
            t = self.offset_m
            _mark(reason, l_m > self.max_range_m, UnreachableReason.BEYOND_RANGE)
            inside = d_m <= t + CIRCLE_EPS_M
            _mark(reason, inside, UnreachableReason.INSIDE_OFFSET_CIRCLE)
            arm = np.arccos(np.where(inside, 0.0, t / np.where(inside, 1.0, d_m)))
            pan = np.arctan2(y, x)
            tilt = np.arctan2(w_m, l_m) + arm
            _mark(reason, np.cos(tilt) <= HORIZON_EPS, UnreachableReason.ABOVE_HORIZON)
            lim = self.limits
            ok = _within(pan, tilt, lim)
            pan_alt = np.where(pan > 0.0, pan - np.pi, pan + np.pi)
            tilt_alt = np.arctan2(w_m, -l_m) + arm
            alt = ~ok & (np.cos(tilt_alt) > HORIZON_EPS) & _within(pan_alt, tilt_alt, lim)
            pan = np.clip(np.where(alt, pan_alt, pan), lim.pan_min_rad, lim.pan_max_rad)
            tilt = np.clip(np.where(alt, tilt_alt, tilt), lim.tilt_min_rad, lim.tilt_max_rad)
            _mark(reason, ~(ok | alt), UnreachableReason.JOINT_LIMIT)
        bad = reason != 0
        return IkBatch(np.where(bad, np.nan, pan), np.where(bad, np.nan, tilt), reason)

    # --- servo quantization -------------------------------------------------------

    def quantize(self, joints: JointAngles, servo: ServoName | None = None) -> QuantizedJoints:
        """``joints`` rounded to the nearest servo step, kept within the joint limits.

        Steps count from each joint's zero angle (the driver adds the mounting
        offset). Rounding never leaves the limits: a value rounded past a limit is
        moved one step back inside.
        """
        step = (SERVOS[servo] if servo else self.servo).step_rad
        lim = self.limits
        pan_steps = _steps_within(joints.pan_rad, step, lim.pan_min_rad, lim.pan_max_rad)
        tilt_steps = _steps_within(joints.tilt_rad, step, lim.tilt_min_rad, lim.tilt_max_rad)
        return QuantizedJoints(pan_steps, tilt_steps, pan_steps * step, tilt_steps * step)

    def step_displacement(
        self,
        target: tuple[float, float, float] | FloatArray,
        servo: ServoName | None = None,
        plane: Plane = FLOOR,
    ) -> StepDisplacement:
        """How far the dot at ``target`` on ``plane`` moves for one step of each joint.

        The step is +1 (pan counter-clockwise, tilt away from the turret); a tilt
        step that lifts the beam off the plane gives ``inf``.

        Raises:
            TurretUnreachableError: ``target`` cannot be hit.
        """
        step = (SERVOS[servo] if servo else self.servo).step_rad
        j = self.inverse(target)
        p = np.asarray(target, dtype=np.float64)
        moved = (
            self.hit(JointAngles(j.pan_rad + step, j.tilt_rad), plane),
            self.hit(JointAngles(j.pan_rad, j.tilt_rad + step), plane),
        )
        pan_m, tilt_m = (
            math.inf if q is None else float(np.linalg.norm(q - p)) for q in moved
        )
        return StepDisplacement(pan_m, tilt_m)

    def step_displacement_batch(
        self, targets: FloatArray, servo: ServoName | None = None, plane: Plane = FLOOR
    ) -> tuple[FloatArray, FloatArray]:
        """``(pan_m, tilt_m)`` of :meth:`step_displacement` for ``(N, 3)`` targets.

        A measurement map, not joint commands: NaN marks unreachable targets, ``inf``
        a tilt step that leaves the plane.
        """
        step = (SERVOS[servo] if servo else self.servo).step_rad
        ik = self.inverse_batch(targets)
        p = np.asarray(targets, dtype=np.float64)
        out = []
        for dp, dt in ((step, 0.0), (0.0, step)):
            q = self.hit_batch(ik.pan_rad + dp, ik.tilt_rad + dt, plane)
            d = np.linalg.norm(q - p, axis=1)
            out.append(np.where(ik.reachable & ~np.isfinite(d), np.inf, d))
        return out[0], out[1]


def _mark(reason: NDArray[np.int8], where: NDArray[np.bool_], value: UnreachableReason) -> None:
    """Set ``reason`` to ``value`` where ``where`` holds and no reason is set yet."""
    reason[where & (reason == 0)] = value


def _within(pan: FloatArray, tilt: FloatArray, lim: JointLimits) -> NDArray[np.bool_]:
    """The batch form of :meth:`JointLimits.admit`'s test."""
    tol = LIMIT_TOL_RAD
    return np.asarray(
        (pan >= lim.pan_min_rad - tol) & (pan <= lim.pan_max_rad + tol)
        & (tilt >= lim.tilt_min_rad - tol) & (tilt <= lim.tilt_max_rad + tol)
    )


def _steps_within(angle_rad: float, step_rad: float, lo_rad: float, hi_rad: float) -> int:
    steps = round(angle_rad / step_rad)
    while steps * step_rad > hi_rad:
        steps -= 1
    while steps * step_rad < lo_rad:
        steps += 1
    return steps
