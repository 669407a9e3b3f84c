"""What every demo shares: its outcome, relloc with announced, retried rejections, and
the end of a drive."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, TypeVar

from laserturret.devices.feedback import Cue
from laserturret.log import get_logger
from laserturret.relloc.solver import RellocResult
from laserturret.runtime.behaviours import relloc_session
from laserturret.runtime.behaviours.live_relloc import LiveRelloc, LiveReport, lead_target
from laserturret.runtime.control import GoalResult
from laserturret.runtime.demos.machine import StateMachine
from laserturret.runtime.intent import IntentClaim
from laserturret.runtime.robot import DemoAborted, Robot
from laserturret.runtime.targets import Target
from laserturret.runtime.tick import Tick

S = TypeVar("S", bound=Enum)
_LOG = get_logger("runtime.demo")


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
    live: LiveReport | None = None
    """What the drive's live relloc did (``[relloc] live_lead_m``), or None."""
    figures: dict[str, Any] = field(default_factory=dict)


async def relloc_until_accepted(robot: Robot, machine: StateMachine[S], wait: S, relloc: S,
                                outcome: DemoOutcome) -> RellocResult:
    """Button (or, with ``[relloc] trigger = "residual"``, a person following the
    pattern), relloc, feedback; a rejection is announced and retried (never used).

    Raises:
        DemoAborted: rejected ``runtime.relloc_attempts`` times.
    """
    attempts = robot.models.runtime.relloc_attempts
    on_residual = robot.models.relloc_plan.trigger == "residual"
    result: RellocResult | None = None
    for attempt in range(1, attempts + 1):
        if machine.state is not wait:
            machine.go(wait, attempt=attempt)
        if on_residual:
            # No button (IROS 2019): the shape is drawn from now on, and relloc starts
            # when someone follows it.
            await robot.wait_clear()
            machine.go(relloc, attempt=attempt, trigger="residual")
            result = await relloc_session.relloc_on_residual(robot)
        else:
            await robot.wait_button()
            robot.feedback.cue(Cue.BUTTON)
            await robot.wait_clear()
            machine.go(relloc, attempt=attempt)
            result = await relloc_session.relloc(robot)
        outcome.relloc, outcome.relloc_attempts = result, attempt
        if result.accepted:
            robot.feedback.cue(Cue.RELLOC_DONE)
            return result
        robot.feedback.cue(Cue.RELLOC_REJECTED)
    assert result is not None
    raise DemoAborted(f"relloc rejected {attempts} times (last: {result.reason.value})",
                      outcome)


#: The base covers the goal it drives to from this distance on (m: the Kobuki's radius,
#: 0.176 m, and a margin): the dot is under the robot, out of the person's sight and,
#: near the pan axis, out of the turret's reach (the offset beam cannot hit its own
#: foot). From here on the base itself marks the goal: the beam goes off on purpose.
HANDOVER_M = 0.2
#: A drive succeeds only if the dot marked the goal for at least this fraction of the
#: drive's ticks before the hand-over.
MIN_DRIVE_BEAM_ON = 0.9
#: A dot that follows the arm must be shown for at least this fraction of the ticks.
MIN_FOLLOW_BEAM_ON = 0.8


class DriveDot:
    """The dot while the base drives: on ``goal`` (thesis 3.6.2), or with
    ``[relloc] live_lead_m`` held ahead of the turret in ``base_frame`` while the
    estimate is kept live on the rays of a person who follows it
    (``behaviours.live_relloc``). The lead dot is not on the goal, so it is never handed
    over to the base."""

    def __init__(self, robot: Robot, beam: IntentClaim, goal: Target,
                 outcome: DemoOutcome) -> None:
        self._robot, self._beam, self._goal, self._outcome = robot, beam, goal, outcome
        self.live: LiveRelloc | None = None
        self.watch = BeamWatch(robot)

    async def __aenter__(self) -> DriveDot:
        """Mark the goal (or lead, and start the live relloc) and watch the beam."""
        robot, beam = self._robot, self._beam
        lead = robot.models.relloc_plan.live_lead_m
        run = robot.last_relloc_run
        if lead > 0.0 and run is not None and run.result.accepted:
            beam.mark(lead_target(lead))
            self.live = LiveRelloc(robot, run.pair_set)
            self.live.start()
        else:
            beam.mark(self._goal)
            self.watch.handover = beam
        self.watch.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        """Stop watching; end the live relloc (if any) into ``outcome.live``."""
        self.watch.stop()
        if self.live is not None:
            self._outcome.live = await self.live.close()


class BeamWatch:
    """Counts the ticks with the beam on, from :meth:`start` (a per-tick hook), up to
    the hand-over when ``handover`` (the claim that marks the goal) is given: then that
    claim's target is dropped once."""

    def __init__(self, robot: Robot, *, handover: IntentClaim | None = None) -> None:
        self.robot = robot
        self.handover = handover
        self.ticks = 0
        self.on = 0
        self.handed_over = False
        self._remove: Callable[[], None] | None = None

    def start(self) -> None:
        """Count from the next tick on."""
        self._remove = self.robot.add_hook(self._tick)

    def stop(self) -> None:
        """Stop counting."""
        if self._remove is not None:
            self._remove()
            self._remove = None

    @property
    def fraction(self) -> float | None:
        """Beam-on ticks over counted ticks (None before any)."""
        return None if self.ticks == 0 else round(self.on / self.ticks, 3)

    def _tick(self, tick: Tick, now_ns: int) -> None:
        robot = self.robot
        if self.handed_over:
            return
        distance = robot.goal_distance_m()
        if self.handover is not None and distance is not None and distance < HANDOVER_M:
            self.handed_over = True
            self.handover.mark(None)
            _LOG.info("goal handed over to the base", distance_m=round(distance, 3))
            return
        self.ticks += 1
        # The hooks run before the beam is aimed: the last tick's beam is what was shown.
        self.on += robot.beam.on


def finish_drive(robot: Robot, machine: StateMachine[S], done: S, outcome: DemoOutcome,
                 drive: GoalResult, missed: str, watch: BeamWatch) -> DemoOutcome:
    """After the base's drive: the dot off (the watch's hand-over claim, if any, released), the
    outcome (``missed`` says why it failed; a goal the dot did not mark for
    :data:`MIN_DRIVE_BEAM_ON` of the drive fails too), the ``done`` state and its cue."""
    watch.stop()
    outcome.drive = drive
    if watch.handover is not None:
        watch.handover.release()
    fraction = watch.fraction
    # The beam's job while the base drives: marking the goal (up to the hand-over), or
    # leading the robot.
    outcome.figures["beam_on_fraction"] = fraction
    marked = fraction is not None and fraction >= MIN_DRIVE_BEAM_ON
    outcome.success = drive.reached and marked
    shown = "marked the goal" if watch.handover is not None else "led the robot"
    outcome.reason = ("" if outcome.success else missed if not drive.reached else
                      f"the dot {shown} for {fraction} of the drive "
                      f"(below {MIN_DRIVE_BEAM_ON})")
    machine.go(done, reached=drive.reached)
    robot.feedback.cue(Cue.DONE if outcome.success else Cue.FAULT)
    return outcome
