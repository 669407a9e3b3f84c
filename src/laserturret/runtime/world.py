"""The simulated world of the default configuration, built beside the robot.

When every device role is simulated, :func:`build_world` puts the simulators into one
:class:`~laserturret.sim.scene.Scene` (the Kobuki's pose carries the turret, the servos
and the diode put the dot on the floor), places a person with a seeded body, pose and
way of pointing, gives them a plan (the goal they mean, the path they will draw) and the
script of the demo. :class:`SimTruth` then says how the run did against the truth. The
robot itself never sees any of this: it talks to the devices' protocols only.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import math
from collections.abc import Callable, Coroutine
from dataclasses import dataclass
from typing import Any

import numpy as np

from laserturret.config import Settings
from laserturret.config.servos import ServosConfig
from laserturret.geometry.frames import Pose4, wrap_angle
from laserturret.geometry.planes import FLOOR, Plane
from laserturret.geometry.pointing import BodyMeasures, PointingModel
from laserturret.geometry.turret import Turret, Unreachable
from laserturret.relloc.solver import RellocResult
from laserturret.runtime.compose import build_daemon_turret, build_mount, build_pointing
from laserturret.runtime.demos.common import DemoOutcome
from laserturret.runtime.demos.machine import Transition
from laserturret.runtime.robot import Devices
from laserturret.runtime.simulated import (
    SimulatedImu,
    SimulatedKobukiBase,
    SimulatedLaser,
    SimulatedServoBus,
)
from laserturret.sim.person import Person, participant_traits
from laserturret.sim.scene import Scene, ServoMounting
from laserturret.sim.scripts import SCRIPTS, Plan
from laserturret.sim.world import World

#: Places are drawn this far inside the walls and away from drops (m).
WALL_MARGIN_M = 0.6
#: The person stands at least this far from the robot (m).
PERSON_CLEARANCE_M = 1.0
#: The person means places at most this far from their feet (m): farther, a few degrees
#: of pointing error put the dot metres off (the floor is seen at a grazing angle).
PERSON_REACH_M = 3.2
#: The stream a path out of the person's reach is drawn again from (with the seed).
PATH_STREAM = 1
#: The person pointing at the wall stands at least this far in front of it (m).
PERSON_WALL_CLEARANCE_M = 1.0
#: The wall places lie within this of the wall's point, along the wall (m).
WALL_SPAN_M = 0.8
#: A band of the wall the turret reaches must be at least this high to be used (m): the
#: dot has to stay on it while the arm sways and the person steers.
MIN_WALL_BAND_M = 0.15
#: A robot this near its last goal (m) has driven there: the next run needs a new one.
RETURN_M = 0.5
#: Draws before giving up on a placement (a world too small for the plan).
MAX_DRAWS = 10_000
#: A next goal (``--repeat``) is one the turret reaches with this much to spare all round,
#: as a share of the goal's distance from the robot: the dot goes where the system
#: believes the person points, off by their aim error and the relloc's, which grows with
#: the distance (the floor is seen at a grazing angle), and a goal near the edge of the
#: pan range then has its dot out of reach: the person, who never sees it, would wait for
#: ever (the soak's repeat mode stopped so, at pan 145.7 and -146.5 deg against a limit
#: of 145, with a margin of 0.4 m). 0.5 is about 27 deg of pan to spare.
NEXT_GOAL_MARGIN = 0.5


def user_position_error_m(true_pose: Pose4, estimate: Pose4) -> float:
    """Horizontal distance between the true and the estimated user position in
    ``base_frame`` (both poses of ``base_frame`` in ``human``): where the turret would
    mark the user (thesis 4.2)."""
    a, b = true_pose.inverse(), estimate.inverse()
    return math.hypot(a.tx - b.tx, a.ty - b.ty)


class WorldError(ValueError):
    """The simulated world cannot hold the plan (walls too close, no free floor)."""


@dataclass
class SimWorld:
    """The scene, the person's plan and the task that plays their script."""

    scene: Scene
    plan: Plan
    demo: str
    task: asyncio.Task[None] | None = None
    script: Callable[[Scene, Plan], Coroutine[Any, Any, None]] | None = None
    """What the person does instead of the demo's script (``sim.scripts``)."""
    next_goal: Callable[[Pose4], tuple[float, float]] | None = None
    """A new goal the person may mean with the robot at this pose (``world``)."""

    def start(self) -> None:
        """Start the world's clock and the person's script."""
        self.scene.start()
        self._play()

    async def next_run(self) -> None:
        """The demo starts again (``--repeat``, the service): the person, done with the
        last run, plays their script again from where they stand. A person who sent the
        robot somewhere now means a new place (the last goal is under the robot), one
        the turret can show from where the robot stands."""
        await self._stop_script()
        self.scene.person.rest()
        r = self.scene.robot_in_world()
        if self.next_goal is not None and math.dist((r.tx, r.ty), self.plan.goal_world) < RETURN_M:
            with contextlib.suppress(WorldError):
                self.plan = dataclasses.replace(self.plan, goal_world=self.next_goal(r))
        self._play()

    def _play(self) -> None:
        script = self.script if self.script is not None else SCRIPTS[self.demo]
        self.task = asyncio.get_running_loop().create_task(
            script(self.scene, self.plan), name="sim-person")

    async def _stop_script(self) -> None:
        if self.task is not None:
            self.task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self.task
            self.task = None

    async def close(self) -> None:
        """Stop the script and the world."""
        await self._stop_script()
        await self.scene.close()


def simulated(devices: Devices) -> bool:
    """Whether every role is simulated (a world can be built around them)."""
    return (isinstance(devices.servos, SimulatedServoBus)
            and isinstance(devices.base, SimulatedKobukiBase)
            and isinstance(devices.imu, SimulatedImu)
            and isinstance(devices.laser, SimulatedLaser))


def _free(world: World, x: float, y: float) -> bool:
    if world.wall_distance(x, y) < WALL_MARGIN_M:
        return False
    return all(world.has_floor(x + dx, y + dy) for dx, dy in
               ((0, 0), (WALL_MARGIN_M, 0), (-WALL_MARGIN_M, 0), (0, WALL_MARGIN_M),
                (0, -WALL_MARGIN_M)))


def build_world(settings: Settings, devices: Devices, demo: str, seed: int,
                *, wall: bool = False) -> SimWorld:
    """The world of a simulated run (devices must be the simulated ones, not started).

    Raises:
        WorldError: the walls leave no room for the person or the plan.
    """
    assert isinstance(devices.servos, SimulatedServoBus)
    assert isinstance(devices.base, SimulatedKobukiBase)
    assert isinstance(devices.imu, SimulatedImu)
    assert isinstance(devices.laser, SimulatedLaser)
    rng = np.random.default_rng(seed)
    part = settings.sim.participant
    kobuki = devices.base.sim
    floor = kobuki.world
    sx, sy, syaw = settings.mobile_base.sim.start_pose
    robot0 = Pose4(sx, sy, 0.0, syaw)
    mount = build_mount(settings.turret)
    base0 = robot0 @ mount
    turret = build_daemon_turret(settings.turret, settings.servos)
    centre = base0.apply(np.array([*settings.trajectory.center_m, 0.0]))

    sim_wall = sim_wall_plane(settings)
    in_front = None if sim_wall is None else _in_front_of(sim_wall, base0)
    wall_base = turret.wall if wall and turret.wall is not None else None

    def stands_before_wall(x: float, y: float) -> bool:
        # The person faces the wall they point at from the turret's side, not from behind
        # (the simulated world's wall, and the configured one for --wall).
        if in_front is not None and not in_front(x, y):
            return False
        if wall_base is None:
            return True
        p = base0.inverse().apply(np.array([x, y, 0.0]))
        off = float((p - np.asarray(wall_base.point)) @ np.asarray(wall_base.normal))
        return off >= PERSON_WALL_CLEARANCE_M

    person_xy = _place_person(rng, floor, centre, (sx, sy), part.stand_min_m, part.stand_max_m,
                              stands_before_wall)
    person_pose = Pose4(person_xy[0], person_xy[1], 0.0, float(rng.uniform(-math.pi, math.pi)))

    def person_reaches(x: float, y: float) -> bool:
        return PERSON_CLEARANCE_M < math.dist((x, y), person_xy) < PERSON_REACH_M

    def reachable_from_start(x: float, y: float) -> bool:
        p = base0.inverse().apply(np.array([x, y, 0.0]))
        return not isinstance(turret.solve(p), Unreachable)

    def place(lo: float, hi: float, robot: Pose4 = robot0, margin: float = 0.0
              ) -> tuple[float, float]:
        base = robot @ mount
        ring = [(math.cos(a), math.sin(a))
                for a in np.linspace(0.0, 2.0 * math.pi, 8, endpoint=False)] if margin else []
        for _ in range(MAX_DRAWS):
            r, b = rng.uniform(lo, hi), rng.uniform(-math.pi, math.pi)
            x, y = robot.tx + r * math.cos(b), robot.ty + r * math.sin(b)
            around = [(0.0, 0.0)] + [(margin * r * cx, margin * r * cy) for cx, cy in ring]
            reachable = all(not isinstance(turret.solve(base.inverse().apply(
                np.array([x + dx, y + dy, 0.0]))), Unreachable) for dx, dy in around)
            if _free(floor, x, y) and reachable and person_reaches(x, y):
                return float(x), float(y)
        raise WorldError("the simulated world has no room for the goal")

    goal = place(part.goal_min_m, part.goal_max_m)
    path = _path(rng, goal, floor, reachable_from_start)
    if not all(person_reaches(x, y) for x, y in path):
        # A path the person could not point at (as a goal: within their reach): drawn
        # again from a stream of its own, so the rest of the seed's world stays as it was.
        path = _path(np.random.default_rng((seed, PATH_STREAM)), goal, floor,
                     lambda x, y: reachable_from_start(x, y) and person_reaches(x, y))
    surface = (sim_wall if sim_wall is not None else
               turret.wall if wall and turret.wall is not None else FLOOR)
    points = (_wall_points(rng, surface, base0, turret) if surface is not FLOOR else
              tuple((*place(part.goal_min_m, part.goal_max_m), 0.0) for _ in range(3)))
    height = float(rng.uniform(part.height_min_m, part.height_max_m))
    person_model = build_pointing(settings.body, settings.pointing)
    person_model = PointingModel(
        body=BodyMeasures.from_height(height, settings.body.handedness),
        mount_quat=person_model.mount_quat, arm_axis=person_model.arm_axis,
        yaw_origin_rad=person_model.yaw_origin_rad, max_range_m=person_model.max_range_m)
    person = Person(person_model, participant_traits(part, rng), seed=seed)
    scene = Scene(
        kobuki=kobuki, servos=devices.servos.sim, board=devices.imu.board,
        diode=devices.laser.diode, turret=turret,
        mounting=_mounting(settings.servos), mount=mount, person=person,
        person_pose=person_pose, surface=surface,
    )
    plan = Plan(goal, path, points, press_to_relloc=settings.relloc.trigger == "button",
                follow_drive=settings.relloc.live_lead_m > 0.0 and settings.sim.follow_drive)
    return SimWorld(scene, plan, demo,
                    next_goal=lambda robot: place(part.goal_min_m, part.goal_max_m, robot,
                                                  NEXT_GOAL_MARGIN))


def wall_reach_m(wall: Plane, turret: Turret, along_m: float) -> float:
    """How high (m) the turret reaches on ``wall`` (``base_frame``), ``along_m`` from
    its point horizontally: the beam never goes above the horizon, so the reach is a band
    from the wall's foot up to below the turret's height; 0 when it reaches none of it."""
    n = np.asarray(wall.normal)
    along = np.cross(n, (0.0, 0.0, 1.0))
    along /= np.linalg.norm(along)
    foot = np.asarray(wall.point, dtype=np.float64) + along_m * along
    foot[2] = 0.0

    def reaches(z: float) -> bool:
        joints = turret.solve(foot + np.array([0.0, 0.0, z]))
        return not isinstance(joints, Unreachable) and \
            float(turret.beam(joints).direction @ n) < 0.0

    lo, hi = 0.0, turret.height_m + turret.offset_m
    if not reaches(1e-3):
        return 0.0
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if reaches(mid) else (lo, mid)
    return lo


def wall_problem(turret: Turret) -> str | None:
    """Why ``follow-arm --wall`` cannot work with this turret and its configured wall
    (None: it can): the turret must reach a band of the wall at least
    :data:`MIN_WALL_BAND_M` high within :data:`WALL_SPAN_M` of the wall's point."""
    if turret.wall is None:
        return "no wall is configured ([turret.wall])"
    wall = turret.wall
    best = max(wall_reach_m(wall, turret, u)
               for u in np.linspace(-WALL_SPAN_M, WALL_SPAN_M, 9))
    if best >= MIN_WALL_BAND_M:
        return None
    return (f"the turret ([turret] height_m = {turret.height_m} m) reaches at most "
            f"{best:.2f} m up the configured wall ([turret.wall]), below the "
            f"{MIN_WALL_BAND_M} m a dot needs within {WALL_SPAN_M} m of its point; "
            "put the turret on a table or the wall nearer (docs/daemon.md)")


def _wall_points(rng: np.random.Generator, wall: Plane, base0: Pose4, turret: Turret
                 ) -> tuple[tuple[float, float, float], ...]:
    """Three places on the wall within the turret's reach (below its beam's horizon),
    in the middle of that band: where a person who knows the set-up points."""
    n = np.asarray(wall.normal)
    along = np.cross(n, (0.0, 0.0, 1.0))
    along /= np.linalg.norm(along)
    out: list[tuple[float, float, float]] = []
    for _ in range(MAX_DRAWS):
        u = rng.uniform(-WALL_SPAN_M, WALL_SPAN_M)
        top = wall_reach_m(wall, turret, u)
        if top < MIN_WALL_BAND_M:
            continue
        p = (np.asarray(wall.point) + u * along
             + np.array([0.0, 0.0, rng.uniform(0.3, 0.7) * top - float(wall.point[2])]))
        w = base0.apply(p)
        out.append((float(w[0]), float(w[1]), float(w[2])))
        if len(out) == 3:
            return tuple(out)
    raise WorldError(wall_problem(turret) or "the turret reaches too little of the wall")


def _mounting(cfg: ServosConfig) -> ServoMounting:
    return ServoMounting(cfg.pan, cfg.tilt)


def sim_wall_plane(settings: Settings) -> Plane | None:
    """The simulated world's wall (``[sim] wall``) in ``base_frame`` at the start pose,
    facing the turret; None without one."""
    w = settings.sim.wall
    if w is None:
        return None
    b = math.radians(w.bearing_deg)
    c, s = math.cos(b), math.sin(b)
    return Plane.make((w.distance_m * c, w.distance_m * s, 0.0), (-c, -s, 0.0))


def _in_front_of(wall: Plane, base0: Pose4) -> Callable[[float, float], bool]:
    """Whether a world place is on the turret's side of ``wall``, with room to stand."""
    to_base = base0.inverse()

    def ok(x: float, y: float) -> bool:
        p = to_base.apply(np.array([x, y, 0.0]))
        off = float((p - np.asarray(wall.point)) @ np.asarray(wall.normal))
        return off > WALL_MARGIN_M

    return ok


def _place_person(rng: np.random.Generator, floor: World, centre: np.ndarray,
                  robot_xy: tuple[float, float], lo: float, hi: float,
                  ok: Callable[[float, float], bool]) -> tuple[float, float]:
    for _ in range(MAX_DRAWS):
        r, b = rng.uniform(lo, hi), rng.uniform(-math.pi, math.pi)
        x, y = float(centre[0] + r * math.cos(b)), float(centre[1] + r * math.sin(b))
        if _free(floor, x, y) and math.dist((x, y), robot_xy) > PERSON_CLEARANCE_M + 0.5 \
                and ok(x, y):
            return x, y
    raise WorldError("the simulated world has no room for the person")


def _path(rng: np.random.Generator, start: tuple[float, float], floor: World,
          ok: Callable[[float, float], bool]) -> tuple[tuple[float, float], ...]:
    """A drawn path from ``start``: two legs of 0.8-1.2 m with a turn of 60-120 deg."""
    for _ in range(MAX_DRAWS):
        heading = rng.uniform(-math.pi, math.pi)
        pts = [start]
        for turn in (0.0, rng.choice([-1.0, 1.0]) * rng.uniform(math.pi / 3, 2 * math.pi / 3)):
            heading += turn
            length = rng.uniform(0.8, 1.2)
            x, y = pts[-1]
            pts.append((float(x + length * math.cos(heading)),
                        float(y + length * math.sin(heading))))
        if all(_free(floor, x, y) and ok(x, y) for x, y in pts):
            return tuple(pts)
    raise WorldError("the simulated world has no room for the path")


class SimTruth:
    """How a run did against the truth of its world."""

    def __init__(self, world: SimWorld) -> None:
        self.world = world
        self.relloc_truth: Pose4 | None = None

        self.mark_error_m: float | None = None

    def on_transition(self, t: Transition) -> None:
        """The robot stands still until after relloc: snapshot the truth when it ends;
        when the user has been marked, how far the dot is from their feet."""
        scene = self.world.scene
        if t.old == "relloc":
            self.relloc_truth = scene.base_in_human()
        if t.old == "marking_realloc":
            dot = scene.dot_world()
            feet = scene.person_pose
            self.mark_error_m = (None if dot is None else
                                 round(math.hypot(float(dot[0]) - feet.tx,
                                                  float(dot[1]) - feet.ty), 4))

    def relloc_errors(self, result: RellocResult | None) -> dict[str, float | None]:
        """User position error (m, as thesis 4.2) and yaw error (deg) of an estimate."""
        if result is None or result.pose is None or self.relloc_truth is None:
            return {"relloc_position_error_m": None, "relloc_yaw_error_deg": None}
        truth, est = self.relloc_truth, result.pose
        return {
            "relloc_position_error_m": round(user_position_error_m(truth, est), 4),
            "relloc_yaw_error_deg": round(math.degrees(abs(wrap_angle(est.yaw - truth.yaw))), 3),
        }

    def goal_error_m(self, outcome: DemoOutcome) -> float | None:
        """Where the base really ended against the place the person meant."""
        if outcome.drive is None:
            return None
        meant = (self.world.plan.path_world[-1] if outcome.path_odom
                 else self.world.plan.goal_world)
        robot = self.world.scene.robot_in_world()
        return round(math.dist((robot.tx, robot.ty), meant), 4)
