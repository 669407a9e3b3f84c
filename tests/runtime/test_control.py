"""Controllers on the driver and the simulator: square, goals around, trajectory, baseline."""

from __future__ import annotations

import asyncio
import itertools
import math

import pytest

from laserturret.config.mobile_base import GoalControlConfig
from laserturret.devices.kobuki.codec import BaseControl
from laserturret.devices.mobile_base import Pose2D
from laserturret.errors import SafetyError
from laserturret.runtime.control import (
    PID,
    GoalController,
    Progress,
    angle_difference,
    decimate,
    follow_trajectory,
    go_to_goal,
    thesis_move2goal,
    turn_to_heading,
)

from .conftest import RigFactory

STOP = BaseControl(0, 0)
AROUND = [(1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (-1.0, 1.0), (-1.0, 0.0), (-1.0, -1.0),
          (0.0, -1.0), (1.0, -1.0)]


def test_pid_matches_thesis_listing() -> None:
    pid = PID(1.0, 0.5, 0.2)
    assert pid.step(2.0, 0.1) == pytest.approx(1.0 * 2.0 + 0.5 * 0.2)  # no D on first step
    assert pid.step(1.0, 0.1) == pytest.approx(1.0 + 0.2 * (-10.0) + 0.5 * 0.3)


def test_angle_difference_matches_thesis_asserts() -> None:
    assert angle_difference(0.5 * math.pi, 0) == pytest.approx(0.5 * math.pi)
    assert angle_difference(1.5 * math.pi, 0) == pytest.approx(-0.5 * math.pi)
    assert angle_difference(math.pi * -2 / 3, math.pi * 2 / 3) == pytest.approx(math.pi * 2 / 3)
    assert angle_difference(0, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)


def test_decimate_keeps_first_last_and_spacing() -> None:
    pts = [(0.05 * i, 0.0) for i in range(21)]
    kept = decimate(pts, 0.2)
    assert kept[0] == pts[0] and kept[-1] == pts[-1]
    assert all(math.dist(a, b) >= 0.2 - 1e-9 for a, b in itertools.pairwise(kept[:-1]))
    assert decimate(pts, 0.0) == pts
    assert decimate([], 0.2) == []


def test_goal_controller_turns_in_place_when_goal_is_behind() -> None:
    ctl = GoalController(GoalControlConfig(), 0.14, 1.0)
    cmd = ctl.step(Pose2D(0.0, 0.0, 0.0), (-1.0, 0.1), 0.02, final=True)
    assert cmd.turning_in_place and cmd.v_mps == 0.0 and cmd.omega_radps == 1.0
    ahead = ctl.step(Pose2D(0.0, 0.0, math.pi), (-1.0, 0.1), 0.02, final=True)
    assert not ahead.turning_in_place and ahead.v_mps > 0.1


def test_goal_controller_slows_down_before_the_goal() -> None:
    cfg = GoalControlConfig(linear_kp=10.0)
    far = GoalController(cfg, 0.5, 1.0).step(Pose2D(0, 0, 0), (2.0, 0.0), 0.02,
                                            final=True)
    near = GoalController(cfg, 0.5, 1.0).step(Pose2D(0, 0, 0), (0.1, 0.0), 0.02,
                                             final=True)
    assert far.v_mps == 0.5
    assert near.v_mps == pytest.approx(math.sqrt(2 * cfg.decel_mps2 * 0.1))


async def test_square_returns_to_start(make_rig: RigFactory) -> None:
    rig = await make_rig()
    d, cfg = rig.driver, rig.config
    for corner in [(1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.0, 0.0)]:
        r = await go_to_goal(d, corner, cfg, tolerance_m=0.02)
        assert r.reached
    r = await turn_to_heading(d, 0.0, cfg)
    assert r.reached
    await rig.packets(10)
    o = await d.next_odometry()
    t = rig.sim.true_pose
    assert math.hypot(o.pose.x_m, o.pose.y_m) < 0.05
    assert abs(o.pose.yaw_rad) < math.radians(3.0)
    assert math.hypot(t.x_m, t.y_m) < 0.05
    assert abs(t.yaw_rad) < math.radians(3.0)
    assert math.hypot(o.pose.x_m - t.x_m, o.pose.y_m - t.y_m) < 0.01


@pytest.mark.parametrize("goal", AROUND)
async def test_go_to_goal_reaches_goals_around(
    make_rig: RigFactory, goal: tuple[float, float]
) -> None:
    rig = await make_rig(start_pose=(0.5, -0.5, 1.0))
    d, cfg = rig.driver, rig.config
    d.reset_odometry()
    origin = rig.sim.true_pose
    steps: list[Progress] = []
    r = await go_to_goal(d, goal, cfg, progress=steps.append)
    assert r.reached and r.distance_m <= cfg.control.tolerance_m
    await rig.packets(10)
    # The goal in the world frame, from where odometry was reset.
    c, s = math.cos(origin.yaw_rad), math.sin(origin.yaw_rad)
    gx = origin.x_m + c * goal[0] - s * goal[1]
    gy = origin.y_m + s * goal[0] + c * goal[1]
    t = rig.sim.true_pose
    assert math.hypot(t.x_m - gx, t.y_m - gy) <= cfg.control.tolerance_m
    assert rig.sim.command == STOP
    assert steps and steps[-1].distance_m <= cfg.control.tolerance_m
    assert steps[0].distance_m == pytest.approx(math.hypot(*goal), abs=0.01)


async def test_follow_trajectory_passes_every_waypoint(make_rig: RigFactory) -> None:
    rig = await make_rig()
    d, cfg = rig.driver, rig.config
    # A user's wobbly S drawn at 50 Hz: dense, noisy points.
    pts = [(0.02 * i, 0.4 * math.sin(0.02 * i * math.pi / 1.2) + 0.01 * (-1) ** i)
           for i in range(0, 121)]
    waypoints = decimate(pts, 0.2)
    path: list[tuple[float, float]] = []
    reports: list[Progress] = []

    def on_progress(p: Progress) -> None:
        reports.append(p)
        o = d.odometry
        assert o is not None
        path.append((o.pose.x_m, o.pose.y_m))

    r = await follow_trajectory(d, pts, cfg, decimation_m=0.2, progress=on_progress)
    assert r.reached
    assert reports[-1].waypoint_count == len(waypoints)
    indices = [p.waypoint_index for p in reports]
    assert indices == sorted(indices) and indices[-1] == len(waypoints) - 1
    for w in waypoints[:-1]:
        closest = min(math.dist(w, p) for p in path)
        assert closest <= cfg.control.waypoint_tolerance_m + 0.01, w
    assert math.dist(waypoints[-1], path[-1]) <= cfg.control.tolerance_m


async def test_cancel_stops_the_base(make_rig: RigFactory) -> None:
    rig = await make_rig()
    task = asyncio.ensure_future(go_to_goal(rig.driver, (5.0, 0.0), rig.config))
    await rig.packets(30)
    assert rig.sim.command != STOP
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task
    await rig.packets(2)
    assert rig.sim.command == STOP


async def test_timeout_reports_not_reached(make_rig: RigFactory) -> None:
    rig = await make_rig()
    r = await go_to_goal(rig.driver, (5.0, 0.0), rig.config, timeout_s=1.0)
    assert not r.reached and r.elapsed_s == pytest.approx(1.0, abs=0.03)
    await rig.packets(2)
    assert rig.sim.command == STOP


async def test_bumper_aborts_go_to_goal(make_rig: RigFactory) -> None:
    rig = await make_rig(walls=((0.6, -1.0, 0.6, 1.0),))
    with pytest.raises(SafetyError):
        await go_to_goal(rig.driver, (2.0, 0.0), rig.config)
    await rig.packets(2)
    assert rig.sim.command == STOP and rig.driver.safety.latched


async def test_thesis_baseline_reaches_within_its_tolerance(make_rig: RigFactory) -> None:
    rig = await make_rig()
    r = await thesis_move2goal(rig.driver, (1.0, 1.0))
    assert r.reached and r.distance_m < 0.2
    await rig.packets(2)
    assert rig.sim.command == STOP
