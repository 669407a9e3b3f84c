"""The relloc estimate kept live while the base drives (IROS 2018: the robot's motion is
the relloc).

With ``[relloc] live_lead_m`` set, a drive holds the dot still in ``base_frame``,
``live_lead_m`` ahead of the turret; the robot's own motion moves it over the floor, and
a person who keeps following it gives pairs the turret placed independently of their
rays. :class:`LiveRelloc` pairs each ray with the dot at its time, expressed in the
*relloc frame* (``base_frame`` where the robot stood during relloc: the ``odom`` origin,
``mount`` in it), streams them after the pairs of the accepted relloc into a growing
window (:class:`~laserturret.relloc.streaming.StreamingRelloc`, the estimator of
:mod:`.relloc_session`, on a worker thread), and installs each *usable* estimate of a
live pair in the frame tree, as an accepted relloc would be (with its own ray fix when
``[relloc] correct_rays`` is on), while the person's estimate holds (not over one that
expired). An estimate that is not usable is recorded, not installed: a person who
stopped following makes the residual rise within a second or two.

Only this phase feeds it: a dot placed from the person's ray through the estimate (the
dot following the arm, a goal marked from a ray, the goal held in ``odom``) only agrees
with that estimate and teaches it nothing.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from laserturret.geometry.frames import Pose4
from laserturret.log import get_logger
from laserturret.relloc.pairing import NS_PER_S, PairingBuffer, PairSet
from laserturret.relloc.ray_fix import RayFix
from laserturret.relloc.streaming import StreamingEstimate
from laserturret.runtime.behaviours.relloc_session import (
    StreamWorker,
    collect_rays,
    estimator_of,
)
from laserturret.runtime.robot import Robot
from laserturret.runtime.targets import DEFAULT_PERSON, Frame, Target
from laserturret.runtime.tick import Tick

FloatArray = NDArray[np.float64]
_LOG = get_logger("runtime.live_relloc")

#: Live pairs buffered for pairing (a drive's rays come and go; pairs are streamed as
#: soon as they form, so the buffer only spans the latest seconds).
BUFFER_PAIRS = 512


def lead_target(lead_m: float) -> Target:
    """The dot held ``lead_m`` ahead of the turret on the floor, fixed in ``base_frame``."""
    return Target.at(Frame.BASE, (lead_m, 0.0, 0.0))


def in_relloc_frame(mount: Pose4, base_in_odom: Pose4, p_base: FloatArray) -> FloatArray:
    """``p_base`` (the turret's ``base_frame`` now, which is ``base_in_odom`` in
    ``odom``) in the relloc frame: ``base_frame`` where the robot stood at the ``odom``
    origin during relloc, ``mount`` in ``odom`` (metres)."""
    return (mount.inverse() @ base_in_odom).apply(p_base)


@dataclass(frozen=True, slots=True)
class LiveReport:
    """What a live phase did: pairs streamed after the relloc's, estimates fitted on
    them, how many were installed, and the last installed (None if none was)."""

    pairs: int
    updates: int
    installed: int
    estimate: StreamingEstimate | None


class LiveRelloc:
    """Keeps ``person``'s estimate live while started (see the module docstring).

    Args:
        robot: the robot, with an accepted relloc of ``person`` installed.
        seed: the pairs that relloc decided on (``RellocRun.pair_set``).
    """

    def __init__(self, robot: Robot, seed: PairSet, person: str = DEFAULT_PERSON) -> None:
        self.robot = robot
        self.person = person
        self._seed_end_s = float(seed.t_s[-1]) if len(seed) else -np.inf
        # The height the model starts the rays at (the fix's origin shift is from it).
        self._origin_z_m = float(np.mean(seed.origins[:, 2])) if len(seed) else 0.0
        self.buffer = PairingBuffer(BUFFER_PAIRS, max_gap_s=2.5 / robot.models.rate_hz)
        self.worker = StreamWorker(estimator_of(robot, None), self._on_estimate)
        self.worker.push(seed)
        self._next_ns = 0
        self.pairs = 0
        self.updates = 0
        self.installed = 0
        self.last: StreamingEstimate | None = None
        self._collector: asyncio.Task[None] | None = None
        self._remove: Callable[[], None] | None = None

    def start(self) -> None:
        """Collect rays and dots from now on."""
        robot = self.robot
        self._collector = asyncio.get_running_loop().create_task(
            collect_rays(robot, self.buffer), name="live-relloc-rays")
        self._remove = robot.add_hook(self._pair)
        robot.add_dot_listener(self._on_dot)

    def _on_dot(self, stamp_ns: int, p_base: FloatArray) -> None:
        frames = self.robot.frames
        self.buffer.push_dot(stamp_ns, in_relloc_frame(frames.mount, frames.base_in_odom,
                                                        p_base))

    def _pair(self, tick: Tick, now_ns: int) -> None:
        new = self.buffer.pairs(since_ns=self._next_ns)
        if not len(new):
            return
        self._next_ns = round(float(new.t_s[-1]) * NS_PER_S) + 1
        self.pairs += len(new)
        self.worker.push(new)

    def _on_estimate(self, estimate: StreamingEstimate) -> None:
        robot = self.robot
        if estimate.t_s <= self._seed_end_s:
            return  # the relloc's own pairs, already decided on
        if estimate.fitted:
            self.updates += 1
        robot.relloc_estimate = estimate
        now_ns = robot.clock_ns()
        for observer in robot.estimate_listeners:
            observer(estimate, now_ns)
        frames = robot.frames
        if (estimate.fitted and estimate.usable and estimate.pose is not None
                and frames.estimate_stamp_ns_of(self.person) is not None):
            # As an accepted relloc: with its own ray fix (the streaming fit's pitch
            # offset and origin height), and never over an estimate that expired.
            fix = (RayFix.of(estimate.result, self._origin_z_m)
                   if robot.models.solver.correct_rays else None)
            frames.set_relloc(estimate.pose, now_ns, person=self.person, ray_fix=fix)
            self.installed += 1
            self.last = estimate

    async def close(self) -> LiveReport:
        """Stop collecting; what the phase did. A failure of the stream (the worker or
        the ray collector) is logged, never raised: the drive's outcome stands."""
        robot = self.robot
        if self._remove is not None:
            self._remove()
        robot.remove_dot_listener(self._on_dot)
        try:
            if self._collector is not None:
                self._collector.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await self._collector
        except Exception as err:  # reported, the drive goes on
            _LOG.error("live relloc rays failed", error=repr(err))
        try:
            await self.worker.close()
        except Exception as err:  # reported, the drive goes on
            _LOG.error("live relloc stream failed", error=repr(err))
        report = LiveReport(self.pairs, self.updates, self.installed, self.last)
        _LOG.info("live relloc", pairs=report.pairs, installed=report.installed)
        return report
