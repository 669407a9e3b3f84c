"""The relloc estimate kept live while the base drives: the dot's frame, the lead's
bounds, and the daemon end to end (a person who follows the leading dot, one who rests
the arm)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pydantic import ValidationError
from tests.runtime.test_daemon import assert_safe, fast_settings, run_daemon

from laserturret.config import Settings
from laserturret.devices.mobile_base import Pose2D
from laserturret.geometry.frames import Pose4
from laserturret.relloc.streaming import StreamingEstimate
from laserturret.runtime.behaviours.live_relloc import in_relloc_frame
from laserturret.runtime.daemon import Daemon, RunOptions
from laserturret.runtime.targets import FrameTree, pose_of

_coord = st.floats(-3.0, 3.0)
_yaw = st.floats(-math.pi, math.pi)


@given(mx=_coord, my=_coord, myaw=_yaw, x=_coord, y=_coord, yaw=_yaw, px=_coord, py=_coord)
def test_a_point_fixed_on_the_floor_has_one_place_in_the_relloc_frame(
        mx: float, my: float, myaw: float, x: float, y: float, yaw: float,
        px: float, py: float) -> None:
    # A point of the floor, seen from the turret with the robot at the odom origin and
    # after it drove anywhere: the same point of the relloc frame.
    frames = FrameTree(Pose4(mx, my, 0.0, myaw))
    p_odom = np.array([px, py, 0.0])
    at_relloc = frames.base_in_odom.inverse().apply(p_odom)
    frames.robot_in_odom = pose_of(Pose2D(x, y, yaw))
    now = frames.base_in_odom.inverse().apply(p_odom)
    got = in_relloc_frame(frames.mount, frames.base_in_odom, now)
    np.testing.assert_allclose(got, at_relloc, atol=1e-9)


def test_a_lead_under_the_robot_or_beyond_the_range_is_refused_naming_the_key() -> None:
    for lead in (0.1, 7.5):
        with pytest.raises(ValidationError, match="live_lead_m"):
            Settings(relloc={"live_lead_m": lead})
    assert Settings(relloc={"live_lead_m": 0.0}).relloc.live_lead_m == 0.0


async def test_a_person_who_follows_the_leading_dot_keeps_the_estimate_live() -> None:
    settings = fast_settings(relloc={"live_lead_m": 1.0})
    daemon = Daemon(settings, RunOptions("go-to-goal", seed=3))
    seen: list[StreamingEstimate] = []
    daemon.robot.estimate_listeners.append(lambda e, now: seen.append(e))
    report = await run_daemon(daemon)
    d = report.as_dict()
    assert report.success, d
    assert d["states"] == ["wait_button", "relloc", "wait_goal_point", "moving", "done"]
    # The drive's pairs were streamed after the relloc's, and usable estimates of them
    # were installed in the frame tree, the last one still there.
    assert d["relloc_live_pairs"] > 100 and d["relloc_live_updates"] > 20
    assert d["relloc_live_installed"] > 0
    # What the frame tree holds now is the drive's last usable estimate, not the relloc's.
    robot = daemon.robot
    assert robot.last_relloc_run is not None
    relloc_end = float(robot.last_relloc_run.pair_set.t_s[-1])
    installed = [e for e in seen if e.t_s > relloc_end and e.fitted and e.usable]
    assert len(installed) == d["relloc_live_installed"]
    last = installed[-1].pose
    assert last is not None and robot.last_relloc_run.result.pose != last
    assert robot.frames.odom_in_human == last @ robot.frames.mount.inverse()
    assert d["relloc_live_position_error_m"] < 0.3
    # The leading dot was shown while the base drove (never handed over: not on the goal).
    assert d["beam_on_fraction"] >= 0.9
    assert d["goal_error_m"] < 0.2
    assert_safe(report, daemon)


async def test_a_person_who_rests_the_arm_leaves_the_estimate_as_good() -> None:
    # Not told to follow: their rays point at their feet while the dot leads the robot.
    # The pairs are collected, and what the drive leaves installed is within a few
    # centimetres of the relloc's estimate (seeds 1-10: at most 0.012 m worse).
    settings = fast_settings(relloc={"live_lead_m": 1.0}, sim={"follow_drive": False})
    daemon = Daemon(settings, RunOptions("go-to-goal", seed=3))
    report = await run_daemon(daemon)
    d = report.as_dict()
    assert report.success, d
    assert d["relloc_live_pairs"] > 100
    assert d["relloc_live_installed"] < d["relloc_live_updates"] / 4
    assert d["relloc_live_position_error_m"] < d["relloc_position_error_m"] + 0.03
    assert_safe(report, daemon)
