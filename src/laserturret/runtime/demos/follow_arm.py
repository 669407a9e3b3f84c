"""``follow-arm`` (thesis 3.6.1, figure 3.4): relloc, then the dot follows the user's
pointing on the floor, or on the configured wall (thesis 3.3.2), until the button."""

from __future__ import annotations

from enum import Enum

from laserturret.devices.feedback import Cue
from laserturret.runtime.demos.common import DemoOutcome, relloc_until_accepted
from laserturret.runtime.demos.machine import StateMachine
from laserturret.runtime.robot import Robot


class State(Enum):
    """The demo's states (listing B.3 ``following_arm``)."""

    WAIT_BUTTON = "wait_button"
    RELLOC = "relloc"
    FOLLOWING = "following_arm"
    DONE = "done"


TRANSITIONS = {
    State.WAIT_BUTTON: {State.RELLOC},
    State.RELLOC: {State.WAIT_BUTTON, State.FOLLOWING},
    State.FOLLOWING: {State.DONE},
    State.DONE: set(),
}


async def run(robot: Robot, machine: StateMachine[State], *, wall: bool = False
              ) -> DemoOutcome:
    """Run the demo once; ``wall`` puts the dot on the configured wall."""
    outcome = DemoOutcome(success=False)
    await relloc_until_accepted(robot, machine, State.WAIT_BUTTON, State.RELLOC, outcome)
    robot.point_at_wall = robot.allow_wall = wall
    machine.go(State.FOLLOWING, wall=wall)
    stop = robot.follow_arm()
    try:
        await robot.wait_button()
    finally:
        stop()
        robot.point_at_wall = robot.allow_wall = False
    outcome.success = True
    outcome.figures["beam_on_ticks"] = robot.counters.beam_on_ticks
    machine.go(State.DONE)
    robot.feedback.cue(Cue.DONE)
    return outcome
