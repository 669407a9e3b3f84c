"""What the simulated person does in each demo, step by step, as a person would.

Each script acts only through what a real person has: the bracelet's button, their arm
(the scene's :class:`~laserturret.sim.person.Person`), their eyes (the dot, through the
scene) and their ears (the base's sounds, :meth:`Scene.hear`). The plan says what they
mean: a goal, a path (world frame, metres). :func:`take_pose` is what they do when
``calibrate imu`` asks them for one of its static poses.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import math
from collections.abc import Callable, Coroutine
from dataclasses import dataclass
from typing import Any

import numpy as np

from laserturret.devices.feedback import Cue
from laserturret.sim.person import Person
from laserturret.sim.scene import STEP_S, Scene

#: A person takes this long to press the button after the robot is ready (s).
THINK_S = 1.0
#: Walking the dot along a path (m/s), as the thesis' users drew slowly.
DRAW_SPEED_MPS = 0.3
#: In ``follow-arm`` the person steers the dot to each of their places for this long (s).
FOLLOW_PLACE_S = 3.0


@dataclass(frozen=True, slots=True)
class Plan:
    """What the person means: where to send the robot, which path to draw (world)."""

    goal_world: tuple[float, float]
    path_world: tuple[tuple[float, float], ...]
    points_world: tuple[tuple[float, float, float], ...]
    """Places to steer the dot to in ``follow-arm`` (on the floor, or on the wall)."""
    press_to_relloc: bool = True
    """Press the button to start relloc; False: just start following the turret's
    pattern (``[relloc] trigger = "residual"``)."""
    follow_drive: bool = False
    """Follow the dot while the base drives (``[relloc] live_lead_m``: it leads the
    robot); False: rest the arm once the goal is confirmed."""


def _floor(scene: Scene, xy: tuple[float, float]) -> np.ndarray:
    return scene.to_human(np.array([xy[0], xy[1], 0.0]))


async def _relloc(scene: Scene, plan: Plan) -> None:
    """Press (or, with no button needed, just start), follow the dot until the base says
    it is done; retry on a rejection."""
    await asyncio.sleep(THINK_S)
    while True:
        if plan.press_to_relloc:
            await scene.press_button()
        scene.person.follow_dot()
        cue = await scene.hear(Cue.RELLOC_DONE, Cue.RELLOC_REJECTED)
        if cue is Cue.RELLOC_DONE:
            return
        scene.person.rest()
        await asyncio.sleep(THINK_S)


async def _point_until_confirmed(scene: Scene, xy: tuple[float, float]) -> None:
    scene.person.point_at(_floor(scene, xy))
    await scene.hear(Cue.CONFIRMED)


async def _while_driving(scene: Scene, plan: Plan) -> None:
    """Follow the dot until the drive's end is heard (when told to), then rest."""
    if plan.follow_drive:
        scene.person.follow_dot()
        await scene.hear(Cue.DONE, Cue.FAULT)
    scene.person.rest()


async def go_to_goal(scene: Scene, plan: Plan) -> None:
    """Relloc, point at the goal until the beep; rest (or follow the leading dot)."""
    await _relloc(scene, plan)
    await _point_until_confirmed(scene, plan.goal_world)
    await _while_driving(scene, plan)


async def follow_trajectory(scene: Scene, plan: Plan) -> None:
    """Relloc, hold the start, drag the dot along the path, hold the end; rest (or
    follow the leading dot)."""
    await _relloc(scene, plan)
    path = plan.path_world
    await _point_until_confirmed(scene, path[0])
    for a, b in itertools.pairwise(path):
        steps = max(1, math.ceil(math.dist(a, b) / (DRAW_SPEED_MPS * STEP_S)))
        for k in range(1, steps + 1):
            f = k / steps
            xy = (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]))
            scene.person.point_at(_floor(scene, xy), keep_correction=True)
            await asyncio.sleep(STEP_S)
    await scene.hear(Cue.CONFIRMED)
    await _while_driving(scene, plan)


async def relloc_mark(scene: Scene, plan: Plan) -> None:
    """Relloc, then stand and watch."""
    await _relloc(scene, plan)
    scene.person.rest()


async def follow_arm(scene: Scene, plan: Plan) -> None:
    """Relloc, steer the dot to a few places for :data:`FOLLOW_PLACE_S` each (keeping
    what they learned of their aim from one to the next), press the button to end. Told
    that the dot is out of reach on the wall, they search for it up and down the wall
    (:meth:`Person.search`; on the floor the places are within reach)."""
    await _relloc(scene, plan)
    on_wall = any(z > 0.0 for _, _, z in plan.points_world)
    searcher = (asyncio.get_running_loop().create_task(_search_when_told(scene))
                if on_wall else None)
    try:
        for k, p in enumerate(plan.points_world):
            scene.person.point_at(scene.to_human(np.asarray(p, dtype=np.float64)),
                                  keep_correction=k > 0)
            await asyncio.sleep(FOLLOW_PLACE_S)
    finally:
        if searcher is not None:
            searcher.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await searcher
    scene.person.rest()
    await scene.press_button()


async def calibrate_wall(scene: Scene, plan: Plan) -> None:
    """Relloc, then keep following the dot over the wall until the robot says it is
    done (or gives up), rest."""
    await _relloc(scene, plan)
    scene.person.follow_dot()
    await scene.hear(Cue.DONE, Cue.FAULT)
    scene.person.rest()


async def _search_when_told(scene: Scene) -> None:
    while True:
        await scene.hear(Cue.OUT_OF_REACH)
        scene.person.search()


async def idle(scene: Scene, plan: Plan) -> None:
    """Nothing to do (the turret draws alone)."""


async def distracted(scene: Scene, plan: Plan) -> None:
    """Never follow the turret: point at one place after another (their goal, the
    path's corners, the follow-arm places), now and then rest the arm, for ever."""
    places = [plan.goal_world, *plan.path_world, *((x, y) for x, y, _ in plan.points_world)]
    for k in itertools.count():
        xy = places[k % len(places)]
        if k % 3 == 2:
            scene.person.rest()
        else:
            scene.person.point_at(_floor(scene, xy), feedback=False)
        await asyncio.sleep(2.5)


#: The static poses of ``calibrate imu`` (docs/imu.md): the straight arm's direction in
#: ``human`` (x ahead, z up), palm down.
CALIBRATION_POSES: dict[str, tuple[float, float, float]] = {
    "hanging": (0.0, 0.0, -1.0),
    "forward": (1.0, 0.0, 0.0),
}


def take_pose(person: Person, pose: str) -> None:
    """Asked for the static pose ``pose`` (a key of :data:`CALIBRATION_POSES`), the
    person holds the arm that way until asked for the next.

    Raises:
        KeyError: a pose the person was never told about.
    """
    person.hold_arm(np.asarray(CALIBRATION_POSES[pose], dtype=np.float64))


SCRIPTS: dict[str, Callable[[Scene, Plan], Coroutine[Any, Any, None]]] = {
    "go-to-goal": go_to_goal,
    "follow-trajectory": follow_trajectory,
    "relloc-mark": relloc_mark,
    "follow-arm": follow_arm,
    "draw": idle,
    "calibrate-wall": calibrate_wall,
}

