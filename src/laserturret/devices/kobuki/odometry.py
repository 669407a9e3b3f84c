"""Kobuki odometry from wheel encoders and the factory-calibrated gyro (pure).

As the official driver and ``kobuki_node`` do it (reference section 5): encoder and
timestamp deltas are uint16 differences reinterpreted as int16, so wrap-around at
65536 is invisible; the first packet only initialises. Heading comes from the gyro
(``angle`` in 0.01 deg) minus an offset captured from the first reading and again on
:meth:`KobukiOdometry.reset`; without the gyro it is integrated from the encoders.

One cheap change from the official first-order update: the translation is applied
along the mean of the headings before and after the step (midpoint rule), which
removes the first-order drift on arcs.
"""

from __future__ import annotations

import math

from laserturret.devices.kobuki.codec import BasicSensorData, InertialSensor
from laserturret.devices.mobile_base import Odometry, Pose2D
from laserturret.geometry.frames import wrap_angle

#: Wheel angle per encoder tick: 2 pi / (52 ticks * 6545/132 gear ratio).
TICK_TO_RAD = 0.002436916871363930
WHEEL_RADIUS_M = 0.035
#: Wheel centre to wheel centre.
WHEELBASE_M = 0.230
#: Metres of wheel travel per encoder tick.
TICK_TO_M = TICK_TO_RAD * WHEEL_RADIUS_M
#: One gyro / yaw unit: 0.01 deg.
CDEG_TO_RAD = math.radians(0.01)
#: dt used until two distinct firmware timestamps have been seen: the 50 Hz period.
DEFAULT_DT_S = 0.020


def delta16(current: int, last: int) -> int:
    """Signed difference of two uint16 counters that may have wrapped."""
    d = (current - last) & 0xFFFF
    return d - 0x10000 if d >= 0x8000 else d


class KobukiOdometry:
    """Dead reckoning in ``odom`` (x forward, y left, yaw CCW) from feedback packets."""

    __slots__ = (
        "_dt_s",
        "_gyro_rad",
        "_heading_offset",
        "_last",
        "_odometry",
        "_theta",
        "_use_gyro",
        "_x",
        "_y",
    )

    def __init__(self, *, use_gyro_heading: bool = True) -> None:
        self._use_gyro = use_gyro_heading
        self._last: BasicSensorData | None = None
        self._dt_s = DEFAULT_DT_S
        self._x = 0.0
        self._y = 0.0
        self._theta = 0.0
        self._gyro_rad: float | None = None
        self._heading_offset: float | None = None
        self._odometry: Odometry | None = None

    @property
    def odometry(self) -> Odometry | None:
        """The latest estimate, ``None`` before the first update."""
        return self._odometry

    def reset(self) -> None:
        """Put the origin of ``odom`` at the current pose (gyro offset re-captured)."""
        self._x = self._y = self._theta = 0.0
        self._heading_offset = self._gyro_rad
        if self._odometry is not None:
            o = self._odometry
            self._odometry = Odometry(o.stamp_ns, Pose2D(0.0, 0.0, 0.0), o.v_mps, o.omega_radps)

    def update(
        self, basic: BasicSensorData, inertial: InertialSensor | None, stamp_ns: int
    ) -> Odometry:
        """Advance by one feedback packet; ``inertial`` is ``None`` if it was missing."""
        gyro_rate = 0.0
        if inertial is not None:
            self._gyro_rad = inertial.angle_cdeg * CDEG_TO_RAD
            gyro_rate = inertial.angle_rate_cdeg_s * CDEG_TO_RAD
            if self._heading_offset is None:
                self._heading_offset = self._gyro_rad
        last = self._last
        self._last = basic
        ds = d_theta = 0.0
        if last is not None:
            dl = delta16(basic.left_encoder, last.left_encoder) * TICK_TO_M
            dr = delta16(basic.right_encoder, last.right_encoder) * TICK_TO_M
            dts = delta16(basic.timestamp_ms, last.timestamp_ms)
            if dts > 0:
                self._dt_s = dts / 1000.0
            ds = 0.5 * (dl + dr)
            d_theta = (dr - dl) / WHEELBASE_M
        theta_prev = self._theta
        gyro = self._use_gyro and self._gyro_rad is not None
        if gyro:
            assert self._gyro_rad is not None and self._heading_offset is not None
            theta = wrap_angle(self._gyro_rad - self._heading_offset)
            omega = gyro_rate
        else:
            theta = wrap_angle(theta_prev + d_theta)
            omega = d_theta / self._dt_s
        mid = theta_prev + 0.5 * wrap_angle(theta - theta_prev)
        self._x += ds * math.cos(mid)
        self._y += ds * math.sin(mid)
        self._theta = theta
        odo = Odometry(stamp_ns, Pose2D(self._x, self._y, theta), ds / self._dt_s, omega)
        self._odometry = odo
        return odo
