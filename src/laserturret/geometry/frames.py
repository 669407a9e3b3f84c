"""Rotations, rigid transforms and the 4-parameter relloc pose.

Quaternions are ``(x, y, z, w)``, scalar last, as everywhere in laserturret. All
functions accept one quaternion (shape ``(4,)``) or a batch (``(N, 4)``) and do not
require unit length on input unless stated.

Frames named here: ``base_frame`` (turret: x forward, z up, origin on the floor under
the pan axis) and ``human_footprint`` (user: origin at the feet, x forward, y left,
z up). Relloc estimates ``T_human_base``: ``p_human = Rz(yaw) p_base + t``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

Quat = tuple[float, float, float, float]
"""One quaternion as plain floats ``(x, y, z, w)``: the form device roles carry."""

IDENTITY_QUAT: Quat = (0.0, 0.0, 0.0, 1.0)

#: Above this cosine of the angle between two quaternions (about 3.6 degrees of
#: rotation apart), slerp's ``sin(theta)`` is too small to divide by safely;
#: normalised linear interpolation is then within ~1e-7 of the true arc.
SLERP_LINEAR_DOT = 0.9995


def quat_tuple(q: ArrayLike) -> Quat:
    """One quaternion as a tuple of Python floats (no normalisation)."""
    a = np.asarray(q, dtype=np.float64).reshape(4)
    return (float(a[0]), float(a[1]), float(a[2]), float(a[3]))


def quat_normalize(q: ArrayLike) -> FloatArray:
    """``q`` scaled to unit length (shape kept).

    Raises:
        ValueError: a quaternion has (nearly) zero length.
    """
    a = np.asarray(q, dtype=np.float64)
    n = np.linalg.norm(a, axis=-1, keepdims=True)
    if np.any(n < 1e-12):
        raise ValueError("quaternion has zero length")
    return np.asarray(a / n, dtype=np.float64)


def quat_multiply(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``)."""
    p = np.asarray(a, dtype=np.float64)
    q = np.asarray(b, dtype=np.float64)
    x1, y1, z1, w1 = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    x2, y2, z2, w2 = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        ],
        axis=-1,
    )


def quat_conjugate(q: ArrayLike) -> FloatArray:
    """The conjugate (the inverse, for unit quaternions)."""
    a = np.array(q, dtype=np.float64)
    a[..., :3] *= -1.0
    return a


def quat_from_axis_angle(axis: ArrayLike, angle_rad: float) -> FloatArray:
    """The rotation by ``angle_rad`` about ``axis`` (any non-zero length)."""
    ax = np.asarray(axis, dtype=np.float64)
    ax = ax / np.linalg.norm(ax)
    h = 0.5 * angle_rad
    return np.array([*(ax * math.sin(h)), math.cos(h)])


def quat_from_yaw(yaw_rad: float) -> FloatArray:
    """The rotation by ``yaw_rad`` about +z."""
    h = 0.5 * yaw_rad
    return np.array([0.0, 0.0, math.sin(h), math.cos(h)])


def quat_slerp(
    a: Sequence[float] | FloatArray, b: Sequence[float] | FloatArray, u: float
) -> Quat:
    """The unit rotation ``u`` of the way from ``a`` (``u = 0``) to ``b`` (``u = 1``).

    Spherical linear interpolation along the shorter arc (``b`` is negated when the
    two lie in opposite hemispheres); inputs need not be unit length. One
    quaternion each, in plain float arithmetic: simulators call it per sample.

    Raises:
        ValueError: a quaternion has (nearly) zero length.
    """
    p = [float(c) for c in a]
    q = [float(c) for c in b]
    na = math.sqrt(sum(c * c for c in p))
    nb = math.sqrt(sum(c * c for c in q))
    if na < 1e-12 or nb < 1e-12:
        raise ValueError("quaternion has zero length")
    dot = sum(x * y for x, y in zip(p, q, strict=True)) / (na * nb)
    sign = 1.0
    if dot < 0.0:
        sign, dot = -1.0, -dot
    if dot > SLERP_LINEAR_DOT:
        wa, wb = 1.0 - u, u
    else:
        theta = math.acos(dot)
        wa, wb = math.sin((1.0 - u) * theta), math.sin(u * theta)
    wa, wb = wa / na, sign * wb / nb
    m = [wa * x + wb * y for x, y in zip(p, q, strict=True)]
    n = math.sqrt(sum(c * c for c in m))
    return (m[0] / n, m[1] / n, m[2] / n, m[3] / n)


def quat_to_matrix(q: ArrayLike) -> FloatArray:
    """Rotation matrices, shape ``(3, 3)`` or ``(N, 3, 3)``; ``q`` is normalised first."""
    u = quat_normalize(q)
    x, y, z, w = u[..., 0], u[..., 1], u[..., 2], u[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    m = np.stack(
        [
            1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),
            2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),
            2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy),
        ],
        axis=-1,
    )
    return np.asarray(m.reshape((*u.shape[:-1], 3, 3)), dtype=np.float64)


def quat_from_matrix(m: ArrayLike) -> FloatArray:
    """The unit quaternion (``w >= 0``) of one rotation matrix."""
    r = np.asarray(m, dtype=np.float64)
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, s / 4]
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q = [s / 4, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s, (r[2, 1] - r[1, 2]) / s]
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        q = [(r[0, 1] + r[1, 0]) / s, s / 4, (r[1, 2] + r[2, 1]) / s, (r[0, 2] - r[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        q = [(r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, s / 4, (r[1, 0] - r[0, 1]) / s]
    out = quat_normalize(q)
    return -out if out[3] < 0 else out


def quat_rotate(q: ArrayLike, v: ArrayLike) -> FloatArray:
    """``v`` rotated by ``q``; broadcasts ``(4,)``/``(N, 4)`` against ``(3,)``/``(N, 3)``."""
    m = quat_to_matrix(q)
    return np.asarray(np.einsum("...ij,...j->...i", m, np.asarray(v, dtype=np.float64)))


def quat_rotate_point(
    q: Sequence[float] | FloatArray, v: Sequence[float] | FloatArray
) -> tuple[float, float, float]:
    """One vector ``v`` rotated by one quaternion ``q`` (normalised first), in plain
    float arithmetic: the per-sample form of :func:`quat_rotate`.

    Raises:
        ValueError: ``q`` has (nearly) zero length.
    """
    qx, qy, qz, qw = (float(c) for c in q)
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if n < 1e-12:
        raise ValueError("quaternion has zero length")
    qx, qy, qz, qw = qx / n, qy / n, qz / n, qw / n
    vx, vy, vz = (float(c) for c in v)
    # v' = v + w t + q x t with t = 2 q x v.
    tx, ty, tz = 2.0 * (qy * vz - qz * vy), 2.0 * (qz * vx - qx * vz), 2.0 * (qx * vy - qy * vx)
    return (
        vx + qw * tx + qy * tz - qz * ty,
        vy + qw * ty + qz * tx - qx * tz,
        vz + qw * tz + qx * ty - qy * tx,
    )


def rot_z(yaw_rad: float) -> FloatArray:
    """The 3x3 rotation by ``yaw_rad`` about +z."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def wrap_angle(a: float) -> float:
    """``a`` (radians) wrapped to ``(-pi, pi]``: the one convention of the code base.

    ``pi`` stays ``pi`` and ``-pi`` becomes ``pi`` (the mobile-base role promises
    ``(-pi, pi]``). Exact for any finite input (``math.remainder`` has no rounding
    error); NaN or an infinity gives NaN.
    """
    if not math.isfinite(a):
        return math.nan
    wrapped = math.remainder(a, math.tau)
    return math.pi if wrapped <= -math.pi else wrapped


@dataclass(frozen=True, slots=True)
class Transform:
    """A rigid transform ``p_to = rotation @ p_from + translation`` (metres).

    Compose with ``@``: ``(a @ b).apply(p) == a.apply(b.apply(p))``.
    """

    rotation: FloatArray
    translation: FloatArray

    @staticmethod
    def identity() -> Transform:
        """The transform that changes nothing."""
        return Transform(np.eye(3), np.zeros(3))

    @staticmethod
    def from_quat(q: ArrayLike, translation: ArrayLike = (0.0, 0.0, 0.0)) -> Transform:
        """A transform from a quaternion (x, y, z, w) and a translation."""
        return Transform(quat_to_matrix(q), np.asarray(translation, dtype=np.float64))

    def __matmul__(self, other: Transform) -> Transform:
        return Transform(
            self.rotation @ other.rotation, self.rotation @ other.translation + self.translation
        )

    def inverse(self) -> Transform:
        """The transform that undoes this one."""
        rt = self.rotation.T
        return Transform(rt, -(rt @ self.translation))

    def apply(self, points: ArrayLike) -> FloatArray:
        """Transform points, shape ``(3,)`` or ``(N, 3)``."""
        p = np.asarray(points, dtype=np.float64)
        return np.asarray(p @ self.rotation.T + self.translation, dtype=np.float64)

    def apply_vector(self, vectors: ArrayLike) -> FloatArray:
        """Rotate directions (no translation), shape ``(3,)`` or ``(N, 3)``."""
        return np.asarray(np.asarray(vectors, dtype=np.float64) @ self.rotation.T)

    def as_matrix(self) -> FloatArray:
        """The 4x4 homogeneous matrix."""
        m = np.eye(4)
        m[:3, :3] = self.rotation
        m[:3, 3] = self.translation
        return m


@dataclass(frozen=True, slots=True)
class Pose4:
    """The 4-parameter pose of relloc (thesis 1.3): translation and a yaw about z.

    As a transform from frame B into frame A: ``p_A = Rz(yaw) p_B + (tx, ty, tz)``.
    Relloc's result is the pose of ``base_frame`` in ``human_footprint``.
    """

    tx: float
    ty: float
    tz: float
    yaw: float

    def as_array(self) -> FloatArray:
        """``[tx, ty, tz, yaw]``."""
        return np.array([self.tx, self.ty, self.tz, self.yaw])

    @staticmethod
    def from_array(a: ArrayLike) -> Pose4:
        """From ``[tx, ty, tz, yaw]``; the yaw is wrapped to ``(-pi, pi]``."""
        v = np.asarray(a, dtype=np.float64)
        return Pose4(float(v[0]), float(v[1]), float(v[2]), wrap_angle(float(v[3])))

    def to_transform(self) -> Transform:
        """The same pose as a general rigid transform."""
        return Transform(rot_z(self.yaw), np.array([self.tx, self.ty, self.tz]))

    def __matmul__(self, other: Pose4) -> Pose4:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return Pose4(
            self.tx + c * other.tx - s * other.ty,
            self.ty + s * other.tx + c * other.ty,
            self.tz + other.tz,
            wrap_angle(self.yaw + other.yaw),
        )

    def inverse(self) -> Pose4:
        """The pose of A in B."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return Pose4(
            -(c * self.tx + s * self.ty),
            -(-s * self.tx + c * self.ty),
            -self.tz,
            wrap_angle(-self.yaw),
        )

    def apply(self, points: ArrayLike) -> FloatArray:
        """Map points from B into A, shape ``(3,)`` or ``(N, 3)``."""
        p = np.asarray(points, dtype=np.float64)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        x, y = p[..., 0], p[..., 1]
        return np.stack(
            [c * x - s * y + self.tx, s * x + c * y + self.ty, p[..., 2] + self.tz], axis=-1
        )
