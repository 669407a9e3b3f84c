"""The simulated world's walls: where the turret reaches on the configured wall, a person
who stands before it and means places within that reach; the simulated world's own wall
(``[sim] wall``) as the beam's surface, the person in front of it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from laserturret.config import Settings
from laserturret.geometry.frames import Pose4
from laserturret.geometry.planes import FLOOR, Plane
from laserturret.geometry.turret import Turret, Unreachable
from laserturret.runtime.compose import build_daemon_turret, build_devices, build_mount
from laserturret.runtime.daemon import Daemon, RunOptions
from laserturret.runtime.world import (
    MIN_WALL_BAND_M,
    PERSON_CLEARANCE_M,
    PERSON_REACH_M,
    PERSON_WALL_CLEARANCE_M,
    WALL_MARGIN_M,
    WALL_SPAN_M,
    WorldError,
    build_world,
    sim_wall_plane,
    wall_reach_m,
)

DEFAULT = Settings()


def turret(**turret: object) -> Turret:
    s = Settings(turret=turret) if turret else DEFAULT
    return build_daemon_turret(s.turret, s.servos)


def admits(t: Turret, wall: Plane, p: np.ndarray) -> bool:
    joints = t.solve(p)
    return not isinstance(joints, Unreachable) and \
        float(t.beam(joints).direction @ np.asarray(wall.normal)) < 0.0


@settings(max_examples=40, deadline=None)
@given(along=st.floats(-WALL_SPAN_M, WALL_SPAN_M),
       height=st.floats(0.2, 1.2), distance=st.floats(1.5, 5.0))
def test_the_reach_on_a_wall_is_the_band_the_turret_can_aim_at(
        along: float, height: float, distance: float) -> None:
    t = turret(height_m=height, wall={"point_m": [distance, 0.0, 0.0],
                                      "normal": [-1.0, 0.0, 0.0]})
    assert t.wall is not None
    top = wall_reach_m(t.wall, t, along)
    # Below the horizon: never above the beam's own height.
    assert 0.0 <= top < height + t.offset_m
    if top > 0.01:
        assert admits(t, t.wall, np.array([distance, along, top - 0.005]))
    assert not admits(t, t.wall, np.array([distance, along, top + 0.005]))


def test_the_default_turret_reaches_a_usable_band_of_the_default_wall() -> None:
    t = turret()
    assert t.wall is not None
    assert MIN_WALL_BAND_M <= wall_reach_m(t.wall, t, 0.0) < t.height_m


@pytest.mark.parametrize("seed", range(1, 11))
def test_the_wall_person_stands_before_the_wall_and_means_places_within_reach(
        seed: int) -> None:
    daemon = Daemon(DEFAULT, RunOptions("follow-arm", seed=seed, wall=True))
    assert daemon.world is not None
    scene, t = daemon.world.scene, turret()
    assert t.wall is not None
    base_in_world = scene.base_in_world()
    person = base_in_world.inverse().apply(
        np.array([scene.person_pose.tx, scene.person_pose.ty, 0.0]))
    n = np.asarray(t.wall.normal)
    assert float((person - np.asarray(t.wall.point)) @ n) >= PERSON_WALL_CLEARANCE_M
    for p in daemon.world.plan.points_world:
        q = base_in_world.inverse().apply(np.asarray(p))
        assert abs(float((q - np.asarray(t.wall.point)) @ n)) < 1e-9
        top = wall_reach_m(t.wall, t, float(q[1] - t.wall.point[1]))
        assert 0.3 * top - 1e-9 <= q[2] <= 0.7 * top + 1e-9


@pytest.mark.parametrize("seed", range(1, 21))
def test_the_person_can_point_at_every_point_of_the_path_they_mean(seed: int) -> None:
    # As at a goal: within their reach (farther, the end's dwell never held still: seeds
    # 4 and 6 of follow-trajectory waited for it for ever). A path that was not is drawn
    # again; the rest of the seed's world (the goal, the person) stays the same.
    daemon = Daemon(DEFAULT, RunOptions("follow-trajectory", seed=seed))
    assert daemon.world is not None
    plan, person = daemon.world.plan, daemon.world.scene.person_pose
    for x, y in plan.path_world:
        assert PERSON_CLEARANCE_M < math.dist((x, y), (person.tx, person.ty)) < PERSON_REACH_M


def test_a_path_drawn_again_leaves_the_rest_of_the_seeds_world_as_it_was() -> None:
    # Seed 4's path ran 4.6 m from the person; drawn again, it is another path, and the
    # person, their goal, places and traits are what they were before (2342d36).
    world = Daemon(DEFAULT, RunOptions("follow-trajectory", seed=4)).world
    assert world is not None
    p, plan = world.scene.person_pose, world.plan
    assert (p.tx, p.ty, p.yaw) == pytest.approx((4.905939329, 0.242821458, 2.992327454))
    assert plan.goal_world == pytest.approx((1.841703924, 0.002617412))
    assert plan.path_world[0] == plan.goal_world
    assert plan.path_world[-1] != pytest.approx((0.315083763, -0.638741948))
    assert plan.points_world[0] == pytest.approx((2.106456487, 1.193022780, 0.0))
    assert world.scene.person.traits.bias_rad == pytest.approx((0.086681753, -0.026098780))


def test_a_wall_the_turret_cannot_reach_leaves_no_room_for_the_plan() -> None:
    # Beam horizontal at most 2 deg below: 0.2 m of turret 7 m away reaches nothing usable.
    s = Settings(turret={"height_m": 0.2, "max_range_m": 7.0,
                         "wall": {"point_m": [6.9, 0.0, 0.0], "normal": [-1.0, 0.0, 0.0]}})
    devices = Daemon(DEFAULT, RunOptions("follow-arm", seed=1)).devices
    with pytest.raises(WorldError, match="a dot needs"):
        build_world(s, devices, "follow-arm", 1, wall=True)



def test_no_sim_wall_keeps_the_floor() -> None:
    assert sim_wall_plane(Settings()) is None


@pytest.mark.parametrize("seed", [1, 4, 7])
def test_the_sim_wall_is_the_scene_surface_and_the_person_stands_before_it(
        seed: int) -> None:
    settings = Settings(sim={"wall": {"distance_m": 2.2, "bearing_deg": -30.0}})
    wall = sim_wall_plane(settings)
    assert wall is not None
    b = math.radians(-30.0)
    np.testing.assert_allclose(wall.point, [2.2 * math.cos(b), 2.2 * math.sin(b), 0.0])
    np.testing.assert_allclose(wall.normal, [-math.cos(b), -math.sin(b), 0.0])
    world = build_world(settings, build_devices(settings), "calibrate-wall", seed)
    assert world.scene.surface == wall and world.scene.surface != FLOOR
    sx, sy, syaw = settings.mobile_base.sim.start_pose
    base0 = Pose4(sx, sy, 0.0, syaw) @ build_mount(settings.turret)
    feet = base0.inverse().apply(np.array([world.scene.person_pose.tx,
                                           world.scene.person_pose.ty, 0.0]))
    off = float((feet - np.asarray(wall.point)) @ np.asarray(wall.normal))
    assert off > WALL_MARGIN_M
