"""The simulated floor: bumper sectors, blocking walls, cliffs and wheel drops."""

from __future__ import annotations

import math

from laserturret.config.mobile_base import SimWorldConfig
from laserturret.devices.mobile_base import Bumper, Cliff, Pose2D, WheelDrop
from laserturret.sim.world import BUMPER_MARGIN_M, ROBOT_RADIUS_M, World

WALL = World(walls=((1.0, -5.0, 1.0, 5.0),))


def test_from_config_uses_the_tables() -> None:
    w = World.from_config(SimWorldConfig())
    assert len(w.walls) == 4 and len(w.drops) == 1


def test_bumper_sector_follows_the_contact_bearing() -> None:
    x = 1.0 - ROBOT_RADIUS_M - BUMPER_MARGIN_M / 2
    assert WALL.bumpers(Pose2D(x, 0.0, 0.0)) == Bumper.CENTRE
    assert WALL.bumpers(Pose2D(x, 0.0, math.radians(60))) == Bumper.RIGHT
    assert WALL.bumpers(Pose2D(x, 0.0, math.radians(-60))) == Bumper.LEFT
    assert WALL.bumpers(Pose2D(x, 0.0, math.pi)) == Bumper(0)  # no bumper at the back
    assert WALL.bumpers(Pose2D(0.5, 0.0, 0.0)) == Bumper(0)


def test_wall_blocks_only_motion_into_it() -> None:
    at = Pose2D(1.0 - ROBOT_RADIUS_M + 0.001, 0.0, 0.0)
    assert WALL.blocks(at, Pose2D(at.x_m + 0.002, 0.0, 0.0))
    assert not WALL.blocks(at, Pose2D(at.x_m - 0.002, 0.0, 0.0))
    assert not WALL.blocks(Pose2D(0.0, 0.0, 0.0), Pose2D(0.01, 0.0, 0.0))


def test_cliffs_and_wheel_drops() -> None:
    w = World(drops=((1.0, -1.0, 2.0, 1.0),))
    assert w.cliffs(Pose2D(0.9, 0.0, 0.0)) == Cliff.CENTRE | Cliff.LEFT | Cliff.RIGHT
    assert w.cliffs(Pose2D(0.87, 0.0, 0.0)) == Cliff.CENTRE
    assert w.cliffs(Pose2D(0.5, 0.0, 0.0)) == Cliff(0)
    assert w.wheel_drops(Pose2D(1.5, 0.0, 0.0)) == WheelDrop.LEFT | WheelDrop.RIGHT
    assert w.wheel_drops(Pose2D(1.0, 1.05, 0.0)) == WheelDrop.RIGHT
    assert w.wheel_drops(Pose2D(0.5, 0.0, 0.0)) == WheelDrop(0)
