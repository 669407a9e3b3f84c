"""Go-to-goal and trajectory following on any mobile base (thesis listings B.13, B.14).

Goals are points in the base's ``odom`` frame (x forward, y left, metres; the demos
reset odometry when relloc starts, listing B.11). Every controller runs on the base's
odometry updates (50 Hz for a Kobuki), takes dt from the odometry stamps, reports
progress through an optional callback, stops the base when it ends for any reason
(goal reached, timeout, cancellation, error) and can be cancelled by cancelling its
task. A :class:`~laserturret.errors.SafetyError` from the base (latch set) aborts it.

:func:`go_to_goal` and :func:`follow_trajectory` improve on the thesis where it is
cheap: they turn in place first when the heading error is large (with hysteresis),
scale the forward speed by the cosine of the heading error, and plan a deceleration to
the final goal. :func:`thesis_move2goal` is the thesis' plain controller, kept as the
benchmark baseline: P = 1 on distance, P = 2 on heading, clipped to 0..0.14 m/s and
+-1 rad/s, 10 Hz, until within 0.2 m.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from laserturret.config.mobile_base import GoalControlConfig, MobileBaseConfig
from laserturret.devices.mobile_base import MobileBase, Pose2D
from laserturret.errors import DeviceIOError, SafetyError

#: dt assumed for the very first step, before two odometry stamps exist: 50 Hz.
FIRST_DT_S = 0.020
#: The thesis controller's loop rate (rospy.Rate(10), listing B.14).
THESIS_RATE_HZ = 10.0
#: Heading tolerance of :func:`turn_to_heading` unless given: 1 deg.
HEADING_TOLERANCE_RAD = math.radians(1.0)

Point = tuple[float, float]


class PID:
    """The thesis' PID (listing B.13): no derivative on the first step, rectangle integral."""

    __slots__ = ("_last_e", "_sum_e", "kd", "ki", "kp")

    def __init__(self, kp: float, ki: float = 0.0, kd: float = 0.0) -> None:
        self.kp, self.ki, self.kd = kp, ki, kd
        self._last_e: float | None = None
        self._sum_e = 0.0

    def reset(self) -> None:
        """Forget the integral and the last error."""
        self._last_e = None
        self._sum_e = 0.0

    def step(self, e: float, dt: float) -> float:
        """Output for error ``e``; ``dt`` is the time since the previous step [s]."""
        derivative = 0.0 if self._last_e is None or dt <= 0.0 else (e - self._last_e) / dt
        self._last_e = e
        self._sum_e += e * dt
        return self.kp * e + self.kd * derivative + self.ki * self._sum_e


def angle_difference(a_rad: float, b_rad: float) -> float:
    """``a - b`` wrapped to [-pi, pi] (listing B.13)."""
    return math.atan2(math.sin(a_rad - b_rad), math.cos(a_rad - b_rad))


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def decimate(points: Sequence[Point], min_spacing_m: float) -> list[Point]:
    """Keep a point only if it is ``min_spacing_m`` from the last kept one (thesis 3.6.3).

    The first point is always kept and, unlike the thesis, so is the last (the end the
    user marked). ``min_spacing_m = 0`` keeps every point.
    """
    if not points:
        return []
    kept = [points[0]]
    for p in points[1:]:
        if math.hypot(p[0] - kept[-1][0], p[1] - kept[-1][1]) >= min_spacing_m:
            kept.append(p)
    if kept[-1] != points[-1]:
        kept.append(points[-1])
    return kept


@dataclass(frozen=True, slots=True)
class Progress:
    """One controller step: where we are relative to the current waypoint."""

    stamp_ns: int
    waypoint_index: int
    waypoint_count: int
    distance_m: float
    heading_error_rad: float
    v_mps: float
    omega_radps: float
    turning_in_place: bool


@dataclass(frozen=True, slots=True)
class GoalResult:
    """How a controller ended: ``reached`` False means it timed out."""

    reached: bool
    distance_m: float
    elapsed_s: float
    pose: Pose2D


ProgressCallback = Callable[[Progress], None]


@dataclass(frozen=True, slots=True)
class ControlOutput:
    """A controller output: body velocity and what it was computed from."""

    v_mps: float
    omega_radps: float
    distance_m: float
    heading_error_rad: float
    turning_in_place: bool


class GoalController:
    """The improved go-to-goal law (pure): two PIDs, turn in place, deceleration."""

    def __init__(self, cfg: GoalControlConfig, max_speed_mps: float, max_omega_radps: float):
        self._cfg = cfg
        self._vmax = max_speed_mps
        self._wmax = max_omega_radps
        self.linear = PID(cfg.linear_kp, cfg.linear_ki, cfg.linear_kd)
        self.angular = PID(cfg.angular_kp, cfg.angular_ki, cfg.angular_kd)
        self._turning = False

    def step(self, pose: Pose2D, goal: Point, dt: float, *, final: bool) -> ControlOutput:
        """Velocity towards ``goal`` from ``pose`` (``odom``); decelerates if ``final``."""
        cfg = self._cfg
        dx, dy = goal[0] - pose.x_m, goal[1] - pose.y_m
        d = math.hypot(dx, dy)
        e = angle_difference(math.atan2(dy, dx), pose.yaw_rad)
        # Hysteresis: start turning in place above the threshold, stop at half of it.
        if self._turning:
            self._turning = abs(e) > 0.5 * cfg.turn_in_place_rad
        else:
            self._turning = abs(e) > cfg.turn_in_place_rad
        w = _clip(self.angular.step(e, dt), -self._wmax, self._wmax)
        if self._turning:
            self.linear.reset()
            return ControlOutput(0.0, w, d, e, True)
        v_cap = self._vmax
        if final:
            # The speed from which the planned deceleration stops on the goal point.
            v_cap = min(v_cap, max(cfg.min_speed_mps, math.sqrt(2.0 * cfg.decel_mps2 * d)))
        v = _clip(self.linear.step(d, dt), 0.0, v_cap) * max(0.0, math.cos(e))
        return ControlOutput(v, w, d, e, False)


class _StepTimes:
    """Per odometry update: dt since the previous one and time since the first [s]."""

    __slots__ = ("_last_ns", "_start_ns")

    def __init__(self) -> None:
        self._start_ns: int | None = None
        self._last_ns = 0

    def step(self, stamp_ns: int) -> tuple[float, float]:
        """``(dt, elapsed)`` for an update stamped ``stamp_ns``."""
        if self._start_ns is None:
            self._start_ns = self._last_ns = stamp_ns
            return FIRST_DT_S, 0.0
        dt = (stamp_ns - self._last_ns) / 1e9
        self._last_ns = stamp_ns
        return dt, (stamp_ns - self._start_ns) / 1e9


def _stop(base: MobileBase) -> None:
    # Already stopped by the driver if the latch is set or the link is gone.
    with contextlib.suppress(SafetyError, DeviceIOError):
        base.command_velocity(0.0, 0.0)


async def follow_trajectory(
    base: MobileBase,
    points: Sequence[Point],
    config: MobileBaseConfig,
    *,
    decimation_m: float = 0.0,
    progress: ProgressCallback | None = None,
    timeout_s: float | None = None,
    tolerance_m: float | None = None,
) -> GoalResult:
    """Drive through ``points`` (``odom``), decimated to ``decimation_m`` spacing.

    Intermediate points are passed within ``control.waypoint_tolerance_m`` without
    slowing down; the last is reached within ``tolerance_m`` (default
    ``control.tolerance_m``) with the planned deceleration.

    Args:
        timeout_s: give up (``reached=False``) after this much odometry time.
    """
    ctl_cfg = config.control
    waypoints = decimate(points, decimation_m)
    if not waypoints:
        raise ValueError("follow_trajectory needs at least one point")
    final_tol = ctl_cfg.tolerance_m if tolerance_m is None else tolerance_m
    ctl = GoalController(ctl_cfg, config.max_speed_mps, config.max_omega_radps)
    times = _StepTimes()
    last = len(waypoints) - 1
    index = 0
    try:
        while True:
            odo = await base.next_odometry()
            dt, elapsed = times.step(odo.stamp_ns)
            pose = odo.pose
            while index < last and math.hypot(
                waypoints[index][0] - pose.x_m, waypoints[index][1] - pose.y_m
            ) <= ctl_cfg.waypoint_tolerance_m:
                index += 1
            final = index == last
            cmd = ctl.step(pose, waypoints[index], dt, final=final)
            d = cmd.distance_m
            if progress is not None:
                progress(Progress(odo.stamp_ns, index, len(waypoints), d,
                                  cmd.heading_error_rad, cmd.v_mps, cmd.omega_radps,
                                  cmd.turning_in_place))
            if final and d <= final_tol:
                return GoalResult(True, d, elapsed, odo.pose)
            if timeout_s is not None and elapsed >= timeout_s:
                return GoalResult(False, d, elapsed, odo.pose)
            base.command_velocity(cmd.v_mps, cmd.omega_radps)
    finally:
        _stop(base)


async def go_to_goal(
    base: MobileBase,
    goal: Point,
    config: MobileBaseConfig,
    *,
    tolerance_m: float | None = None,
    progress: ProgressCallback | None = None,
    timeout_s: float | None = None,
) -> GoalResult:
    """Drive to ``goal`` (``odom``) until within ``tolerance_m`` (default from config)."""
    return await follow_trajectory(base, [goal], config, progress=progress,
                                   timeout_s=timeout_s, tolerance_m=tolerance_m)


async def turn_to_heading(
    base: MobileBase,
    yaw_rad: float,
    config: MobileBaseConfig,
    *,
    tolerance_rad: float = HEADING_TOLERANCE_RAD,
    timeout_s: float | None = None,
) -> GoalResult:
    """Turn in place to ``yaw_rad`` (``odom``) with the angular PID.

    ``distance_m`` of the result is the remaining heading error in radians.
    """
    ctl = config.control
    pid = PID(ctl.angular_kp, ctl.angular_ki, ctl.angular_kd)
    wmax = config.max_omega_radps
    times = _StepTimes()
    try:
        while True:
            odo = await base.next_odometry()
            dt, elapsed = times.step(odo.stamp_ns)
            e = angle_difference(yaw_rad, odo.pose.yaw_rad)
            if abs(e) <= tolerance_rad:
                return GoalResult(True, abs(e), elapsed, odo.pose)
            if timeout_s is not None and elapsed >= timeout_s:
                return GoalResult(False, abs(e), elapsed, odo.pose)
            base.command_velocity(0.0, _clip(pid.step(e, dt), -wmax, wmax))
    finally:
        _stop(base)


async def thesis_move2goal(
    base: MobileBase,
    goal: Point,
    *,
    distance_tolerance_m: float = 0.2,
    max_linear_speed_mps: float = 0.14,
    max_angular_speed_radps: float = 1.0,
    timeout_s: float | None = None,
) -> GoalResult:
    """The thesis' ``move2goal`` (listings B.13, B.14), faithfully: the benchmark baseline.

    Every 0.1 s (of odometry time, as ``rospy.Rate(10)``): v = clip(P_lin(distance), 0,
    0.14), omega = clip(P_ang(bearing - yaw), -1, 1) with P_lin = 1, P_ang = 2 and the
    fixed dt 0.1 of the original; loop while distance >= 0.2; then stop.
    """
    dt = 1.0 / THESIS_RATE_HZ
    vel = PID(1.0, 0.0, 0.0)
    ang = PID(2.0, 0.0, 0.0)
    start_ns: int | None = None
    next_ns = 0
    period_ns = round(dt * 1e9)
    try:
        while True:
            odo = await base.next_odometry()
            if start_ns is None:
                start_ns = next_ns = odo.stamp_ns
            if odo.stamp_ns < next_ns:
                continue
            next_ns += period_ns
            elapsed = (odo.stamp_ns - start_ns) / 1e9
            p = odo.pose
            dist = math.hypot(goal[0] - p.x_m, goal[1] - p.y_m)
            if dist < distance_tolerance_m:
                return GoalResult(True, dist, elapsed, p)
            if timeout_s is not None and elapsed >= timeout_s:
                return GoalResult(False, dist, elapsed, p)
            v = _clip(vel.step(dist, dt), 0.0, max_linear_speed_mps)
            bearing = math.atan2(goal[1] - p.y_m, goal[0] - p.x_m)
            w = _clip(ang.step(angle_difference(bearing, p.yaw_rad), dt),
                      -max_angular_speed_radps, max_angular_speed_radps)
            base.command_velocity(v, w)
    finally:
        _stop(base)
