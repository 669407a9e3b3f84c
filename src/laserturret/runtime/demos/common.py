"""What every demo shares: its outcome, relloc with announced, retried rejections, and
the end of a drive."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Any, TypeVar

from laserturret.devices.feedback import Cue
from laserturret.relloc.solver import RellocResult
from laserturret.runtime.control import GoalResult
from laserturret.runtime.demos.machine import StateMachine
from laserturret.runtime.robot import DemoAborted, Robot

S = TypeVar("S", bound=Enum)


@dataclass
class DemoOutcome:
    """How a demo run ended and what it produced (frames as named)."""

    success: bool
    reason: str = ""
    relloc: RellocResult | None = None
    relloc_attempts: int = 0
    goal_odom: tuple[float, float] | None = None
    path_odom: list[tuple[float, float]] = field(default_factory=list)
    drive: GoalResult | None = None
    figures: dict[str, Any] = field(default_factory=dict)


async def relloc_until_accepted(robot: Robot, machine: StateMachine[S], wait: S, relloc: S,
                                outcome: DemoOutcome) -> RellocResult:
    """Button, relloc, feedback; a rejection is announced and retried (never used).

    Raises:
        DemoAborted: rejected ``runtime.relloc_attempts`` times.
    """
    attempts = robot.models.runtime.relloc_attempts
    result: RellocResult | None = None
    for attempt in range(1, attempts + 1):
        if machine.state is not wait:
            machine.go(wait, attempt=attempt)
        await robot.wait_button()
        robot.feedback.cue(Cue.BUTTON)
        await robot.wait_clear()
        machine.go(relloc, attempt=attempt)
        result = await robot.relloc()
        outcome.relloc, outcome.relloc_attempts = result, attempt
        if result.accepted:
            robot.feedback.cue(Cue.RELLOC_DONE)
            return result
        robot.feedback.cue(Cue.RELLOC_REJECTED)
    assert result is not None
    raise DemoAborted(f"relloc rejected {attempts} times (last: {result.reason.value})",
                      outcome)


def finish_drive(robot: Robot, machine: StateMachine[S], done: S, outcome: DemoOutcome,
                 drive: GoalResult, missed: str) -> DemoOutcome:
    """After the base's drive: the dot off, the outcome (``missed`` says why it failed),
    the ``done`` state and its cue."""
    outcome.drive = drive
    robot.laser_target = None
    outcome.success = drive.reached
    outcome.reason = "" if drive.reached else missed
    machine.go(done, reached=drive.reached)
    robot.feedback.cue(Cue.DONE if outcome.success else Cue.FAULT)
    return outcome
