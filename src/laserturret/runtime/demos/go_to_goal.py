"""``go-to-goal`` (thesis 3.6.2, 4.3.1, listings B.8 and B.11): relloc; the user points at
a place for 3 s; the base drives there while the laser keeps marking the goal."""

from __future__ import annotations

from enum import Enum

from laserturret.devices.feedback import Cue
from laserturret.runtime.behaviours.drive import drive_to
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
    WAIT_GOAL = "wait_goal_point"
    MOVING = "moving"
    DONE = "done"


TRANSITIONS = {
    State.WAIT_BUTTON: {State.RELLOC},
    State.RELLOC: {State.WAIT_BUTTON, State.WAIT_GOAL},
    State.WAIT_GOAL: {State.MOVING},
    State.MOVING: {State.DONE},
    State.DONE: set(),
}


async def run(robot: Robot, machine: StateMachine[State]) -> DemoOutcome:
    """Run the demo once."""
    outcome = DemoOutcome(success=False)
    await relloc_until_accepted(robot, machine, State.WAIT_BUTTON, State.RELLOC, outcome)
    machine.go(State.WAIT_GOAL)
    pointed = await dwell(robot)
    robot.feedback.cue(Cue.CONFIRMED)
    gx, gy, _ = robot.frames.to_odom(pointed)
    outcome.goal_odom = (float(gx), float(gy))
    # The goal is fixed in odom: the dot stays on it while the base drives (listing B.3),
    # unless it leads the robot to keep the relloc live (DriveDot).
    with robot.claim("go-to-goal") as beam:
        goal = Target.at(Frame.ODOM, (float(gx), float(gy), 0.0))
        async with DriveDot(robot, beam, goal, outcome) as dot:
            machine.go(State.MOVING, goal_odom=[round(float(gx), 3), round(float(gy), 3)])
            drive = await drive_to(robot, outcome.goal_odom)
        return finish_drive(robot, machine, State.DONE, outcome, drive,
                            "goal not reached in time", dot.watch)
