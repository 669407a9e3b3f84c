"""``follow-trajectory`` (thesis 3.6.3, 4.3.2, listings B.9 and B.12): relloc; a dwell
marks the start; the user draws a path; a dwell marks the end; the base follows the
decimated path."""

from __future__ import annotations

from enum import Enum

import numpy as np
from numpy.typing import NDArray

from laserturret.devices.feedback import Cue
from laserturret.runtime.behaviours.draw_path import draw_path
from laserturret.runtime.behaviours.drive import follow_path
from laserturret.runtime.behaviours.dwell import dwell
from laserturret.runtime.demos.common import (
    DemoOutcome,
    DriveDot,
    finish_drive,
    relloc_until_accepted,
)
from laserturret.runtime.demos.machine import StateMachine
from laserturret.runtime.robot import Robot
from laserturret.runtime.targets import Frame, Target


class State(Enum):
    """The demo's states (names as the thesis' ``state`` topic)."""

    WAIT_BUTTON = "wait_button"
    RELLOC = "relloc"
    WAIT_START = "wait_start_point"
    ACQUIRING = "acquiring_trajectory"
    FOLLOWING = "following_kobuki_trajectory"
    DONE = "done"


TRANSITIONS = {
    State.WAIT_BUTTON: {State.RELLOC},
    State.RELLOC: {State.WAIT_BUTTON, State.WAIT_START},
    State.WAIT_START: {State.ACQUIRING},
    State.ACQUIRING: {State.FOLLOWING},
    State.FOLLOWING: {State.DONE},
    State.DONE: set(),
}


async def run(robot: Robot, machine: StateMachine[State]) -> DemoOutcome:
    """Run the demo once."""
    outcome = DemoOutcome(success=False)
    await relloc_until_accepted(robot, machine, State.WAIT_BUTTON, State.RELLOC, outcome)
    machine.go(State.WAIT_START)
    start = robot.frames.to_odom(await dwell(robot))
    robot.feedback.cue(Cue.CONFIRMED)
    path: list[tuple[float, float]] = [(float(start[0]), float(start[1]))]

    def collect(p_odom: NDArray[np.float64]) -> None:
        path.append((float(p_odom[0]), float(p_odom[1])))

    machine.go(State.ACQUIRING, start_odom=[round(v, 3) for v in path[0]])
    end = robot.frames.to_odom(await draw_path(robot, collect))
    robot.feedback.cue(Cue.CONFIRMED)
    path.append((float(end[0]), float(end[1])))
    outcome.path_odom = path
    outcome.goal_odom = path[-1]
    with robot.claim("follow-trajectory") as beam:
        path_end = Target.at(Frame.ODOM, (path[-1][0], path[-1][1], 0.0))
        async with DriveDot(robot, beam, path_end, outcome) as dot:
            machine.go(State.FOLLOWING, points=len(path))
            drive = await follow_path(robot, path)
        return finish_drive(robot, machine, State.DONE, outcome, drive,
                            "path end not reached in time", dot.watch)
