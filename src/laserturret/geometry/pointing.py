"""The head-finger pointing model (thesis 1.2; ICRA 2019 III-A).

All positions are in ``human_footprint`` (origin at the feet, x forward, y left, z up),
in metres. The ray starts at the eyes, which sit on the body's vertical axis, and
passes through the fingertip of the straight arm::

    arm orientation  R_arm = Rz(-yaw_origin) * R_imu * R_mount
    fingertip        F = shoulder + arm_length * R_arm @ arm_axis
    ray              origin E = (0, 0, eye_height), direction (F - E) / |F - E|

``R_imu`` is the IMU's fused orientation (sensor frame to its world frame, whose z is
up and whose yaw origin is arbitrary); ``R_mount`` rotates the arm frame into the
sensor frame; ``yaw_origin`` is the IMU-world heading that counts as forward.
Roll about the arm has no effect.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from enum import Enum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from laserturret.geometry.frames import (
    IDENTITY_QUAT,
    Quat,
    quat_conjugate,
    quat_from_matrix,
    quat_rotate,
    quat_rotate_point,
    quat_to_matrix,
    rot_z,
)
from laserturret.geometry.planes import FLOOR, PARALLEL_EPS, Plane

FloatArray = NDArray[np.float64]

# Body-segment ratios to stature, Drillis & Contini (1966) as tabulated by Winter,
# "Biomechanics and Motor Control of Human Movement" (4th ed., fig. 4.1). The eye
# height is the standing eye level; the shoulder is the glenohumeral joint; the arm
# runs shoulder -> wrist (upper arm 0.186 + forearm 0.146); the hand length is wrist ->
# fingertip; the lateral offset is half the shoulder width (0.259).
EYE_HEIGHT_RATIO = 0.936
SHOULDER_HEIGHT_RATIO = 0.818
SHOULDER_TO_WRIST_RATIO = 0.186 + 0.146
WRIST_TO_FINGERTIP_RATIO = 0.108
SHOULDER_LATERAL_RATIO = 0.259 / 2.0


class Miss(Enum):
    """Why a pointing ray gives no point on a surface."""

    PARALLEL = "ray parallel to the surface"
    ABOVE_HORIZON = "ray points at or above the horizon"
    BEHIND = "surface lies behind the fingertip"
    OUT_OF_RANGE = "point beyond the maximum range"


@dataclass(frozen=True, slots=True)
class BodyMeasures:
    """The user's body for the pointing model (metres, ``human_footprint``).

    ``shoulder_y_m`` is signed: negative for the right arm (y points left).
    """

    eye_height_m: float
    shoulder_height_m: float
    shoulder_y_m: float
    shoulder_to_wrist_m: float
    wrist_to_fingertip_m: float

    @property
    def arm_length_m(self) -> float:
        """Shoulder to fingertip along the straight arm."""
        return self.shoulder_to_wrist_m + self.wrist_to_fingertip_m

    @staticmethod
    def from_height(
        height_m: float,
        handedness: str = "right",
        *,
        eye_height_m: float | None = None,
        shoulder_height_m: float | None = None,
        shoulder_lateral_m: float | None = None,
        shoulder_to_wrist_m: float | None = None,
        wrist_to_fingertip_m: float | None = None,
    ) -> BodyMeasures:
        """Measures derived from stature with the published segment ratios; a measured
        value given explicitly wins over its derived one. ``handedness`` is ``"right"``,
        ``"left"`` or ``"ignore"`` (shoulder on the body axis)."""

        def pick(value: float | None, ratio: float) -> float:
            return value if value is not None else ratio * height_m

        side = {"right": -1.0, "left": 1.0, "ignore": 0.0}[handedness]
        return BodyMeasures(
            eye_height_m=pick(eye_height_m, EYE_HEIGHT_RATIO),
            shoulder_height_m=pick(shoulder_height_m, SHOULDER_HEIGHT_RATIO),
            shoulder_y_m=side * pick(shoulder_lateral_m, SHOULDER_LATERAL_RATIO),
            shoulder_to_wrist_m=pick(shoulder_to_wrist_m, SHOULDER_TO_WRIST_RATIO),
            wrist_to_fingertip_m=pick(wrist_to_fingertip_m, WRIST_TO_FINGERTIP_RATIO),
        )

    @property
    def eye(self) -> FloatArray:
        """Eye position, on the body axis."""
        return np.array([0.0, 0.0, self.eye_height_m])

    @property
    def shoulder(self) -> FloatArray:
        """Shoulder joint position."""
        return np.array([0.0, self.shoulder_y_m, self.shoulder_height_m])


@dataclass(frozen=True, slots=True)
class Ray:
    """A pointing ray in ``human_footprint``: origin at the eyes, unit direction.

    ``fingertip_s`` is the distance from the origin to the fingertip along the ray;
    a surface closer than that is behind the fingertip.
    """

    origin: FloatArray
    direction: FloatArray
    fingertip_s: float


@dataclass(frozen=True, slots=True)
class PointingModel:
    """IMU orientation -> pointing ray -> point on the floor or a wall."""

    body: BodyMeasures
    mount_quat: Quat = IDENTITY_QUAT
    arm_axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    yaw_origin_rad: float = 0.0
    max_range_m: float = 7.0
    _axis_sensor: tuple[float, float, float] = field(init=False, repr=False, compare=False)
    _yaw_cos_sin: tuple[float, float] = field(init=False, repr=False, compare=False)
    _arm_to_imu: FloatArray = field(init=False, repr=False, compare=False)
    _yaw_origin: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # Derived once: the arm axis in the sensor frame and the yaw-origin rotation; for
        # the inverse (quat_pointing_at, 100 Hz in the bracelet emulator) the constant
        # part of the arm -> IMU rotation.
        a = quat_rotate(self.mount_quat, self.arm_axis)
        object.__setattr__(self, "_axis_sensor", (float(a[0]), float(a[1]), float(a[2])))
        yaw = self.yaw_origin_rad
        object.__setattr__(self, "_yaw_cos_sin", (math.cos(yaw), math.sin(yaw)))
        arm_to_imu = (_yaw_pitch_roll(np.asarray(self.arm_axis), 0.0).T
                      @ quat_to_matrix(quat_conjugate(self.mount_quat)))
        object.__setattr__(self, "_arm_to_imu", arm_to_imu)
        object.__setattr__(self, "_yaw_origin", rot_z(yaw))

    # --- orientation -> ray ---------------------------------------------------------

    def arm_direction(self, q_imu: ArrayLike) -> FloatArray:
        """Unit arm direction(s) in ``human_footprint`` for IMU quaternion(s) (x, y, z, w)."""
        d_world = quat_rotate(q_imu, np.asarray(self._axis_sensor))
        return np.asarray(d_world @ rot_z(-self.yaw_origin_rad).T, dtype=np.float64)

    def rays(self, q_imu: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Origins and unit directions, each ``(N, 3)``, for quaternions ``(N, 4)``."""
        arm = np.atleast_2d(self.arm_direction(q_imu))
        eye = self.body.eye
        finger = self.body.shoulder + self.body.arm_length_m * arm
        v = finger - eye
        d = v / np.linalg.norm(v, axis=1, keepdims=True)
        return np.broadcast_to(eye, d.shape).copy(), d

    def ray(self, q_imu: ArrayLike) -> Ray:
        """The pointing ray for one IMU quaternion (x, y, z, w).

        Scalar arithmetic (this runs at the IMU rate); equals :meth:`rays` for one row.
        """
        dx, dy, dz = quat_rotate_point(np.asarray(q_imu, dtype=np.float64), self._axis_sensor)
        c, s = self._yaw_cos_sin
        body = self.body
        length = body.arm_length_m
        vx = length * (c * dx + s * dy)
        vy = body.shoulder_y_m + length * (-s * dx + c * dy)
        vz = body.shoulder_height_m + length * dz - body.eye_height_m
        n = math.sqrt(vx * vx + vy * vy + vz * vz)
        return Ray(
            np.array([0.0, 0.0, body.eye_height_m]), np.array([vx / n, vy / n, vz / n]), n
        )

    def with_yaw_origin_reset(self, q_imu: ArrayLike) -> PointingModel:
        """The same model with the current arm heading taken as forward (+x)."""
        d = quat_rotate(q_imu, np.asarray(self._axis_sensor))
        return replace(self, yaw_origin_rad=math.atan2(float(d[1]), float(d[0])))

    # --- ray -> point ---------------------------------------------------------------

    def intersect(self, ray: Ray, plane: Plane = FLOOR) -> FloatArray | Miss:
        """Where ``ray`` meets ``plane`` (same frame), or why it does not.

        The range limit is the horizontal distance from the user's feet.
        """
        n = np.asarray(plane.normal)
        denom = float(ray.direction @ n)
        if abs(denom) <= PARALLEL_EPS:
            return Miss.PARALLEL
        s = float((np.asarray(plane.point) - ray.origin) @ n) / denom
        if s <= 0.0:
            horizontal = abs(n[2]) > 0.5 and float((ray.origin - plane.point) @ n) > 0.0
            return Miss.ABOVE_HORIZON if horizontal else Miss.BEHIND
        if s < ray.fingertip_s:
            return Miss.BEHIND
        p = ray.origin + s * ray.direction
        if math.hypot(float(p[0]), float(p[1])) > self.max_range_m:
            return Miss.OUT_OF_RANGE
        return np.asarray(p, dtype=np.float64)

    def floor_point(self, q_imu: ArrayLike) -> FloatArray | Miss:
        """The floor point for one IMU quaternion (x, y, z, w), or why there is none."""
        return self.intersect(self.ray(q_imu), FLOOR)

    # --- target -> orientation (the model's exact inverse) --------------------------

    def quat_pointing_at(self, target: ArrayLike, roll_rad: float = 0.0) -> FloatArray:
        """An IMU quaternion (x, y, z, w) whose ray passes through ``target``.

        The arm has no roll about its own axis unless ``roll_rad`` is given (roll does
        not change the ray). Used by the simulated participant and by tests.
        """
        eye, shoulder, length = self.body.eye, self.body.shoulder, self.body.arm_length_m
        u = np.asarray(target, dtype=np.float64) - eye
        u = u / np.linalg.norm(u)
        # Fingertip on the eye->target line at arm's length from the shoulder:
        # |eye + s u - shoulder| = length; the eye is inside that sphere, so one s > 0.
        w = eye - shoulder
        b = float(u @ w)
        s = -b + math.sqrt(b * b - (float(w @ w) - length * length))
        arm = (eye + s * u - shoulder) / length
        arm_world = self._yaw_origin @ arm
        return quat_from_matrix(_yaw_pitch_roll(arm_world, roll_rad) @ self._arm_to_imu)


def _yaw_pitch_roll(direction: FloatArray, roll_rad: float) -> FloatArray:
    """The rotation Rz(yaw) Ry(pitch) Rx(roll) that takes +x onto ``direction``."""
    d = direction / np.linalg.norm(direction)
    yaw = math.atan2(float(d[1]), float(d[0]))
    pitch = math.atan2(-float(d[2]), math.hypot(float(d[0]), float(d[1])))
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return np.asarray(rot_z(yaw) @ ry @ rx, dtype=np.float64)

