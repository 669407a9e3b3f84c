"""Relloc as the daemon runs it (thesis 3.4, IROS 2018 sec. III, IROS 2019's trigger).

The turret draws the relloc shape in ``base_frame`` while the person follows the dot.
Every ray is paired with the dot commanded at its time (:class:`PairingBuffer`) as soon
as the dots on both sides of it exist, and pushed into a growing-window
:class:`StreamingRelloc` on a worker thread (:class:`StreamWorker`): the estimate of the
moment is on the robot (``Robot.relloc_estimate``) for the status line, the recording
and the live view while the shape is drawn.

When the drawing ends (button trigger, :func:`relloc`):

* early, once the estimate is *settled* (:class:`Settle`): usable (the streaming rules,
  which imply the batch rules) at every update of the last ``settle_s`` seconds, the
  pose moving less than ``settle_m`` and turning less than ``settle_deg`` meanwhile;
* otherwise at the end of a shape once ``max_loops`` shapes are drawn, the last dot then
  held :data:`RELLOC_TAIL_S` more; a further shape is drawn only while the estimate is
  not settled.

Then the batch solver runs once on every pair, off the loop, and decides (accepted:
installed in the frame tree, with what it learned of the person's rays,
:class:`~laserturret.relloc.ray_fix.RayFix`, when ``[relloc] correct_rays`` is on;
rejected: returned, never used).

With ``[relloc] trigger = "residual"`` (:func:`relloc_on_residual`, IROS 2019) nobody
presses a button: the shape is drawn over and over, a sliding window of
``trigger_window_s`` runs all the time, and relloc triggers once that window's estimate
has been accepted with a residual below ``trigger_residual_deg`` for ``trigger_hold_s``
on end (:class:`ResidualTrigger`); the batch solver then decides on the window's pairs.
A person who does not follow gives rays no turret pose explains within the acceptance
rules (residual, span of the dots, range), so nothing triggers.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from laserturret.devices.mobile_base import Pose2D
from laserturret.geometry.frames import wrap_angle
from laserturret.geometry.pointing import Miss
from laserturret.log import get_logger
from laserturret.relloc.pairing import NS_PER_S, PairingBuffer, PairSet
from laserturret.relloc.ray_fix import RayFix
from laserturret.relloc.solver import RellocResult, submit_solve
from laserturret.relloc.streaming import StreamingEstimate, StreamingRelloc
from laserturret.runtime.intent import IntentClaim
from laserturret.runtime.robot import Robot
from laserturret.runtime.targets import DEFAULT_PERSON, Frame, Target
from laserturret.runtime.tick import Tick

FloatArray = NDArray[np.float64]
_LOG = get_logger("runtime.relloc")

#: After the last shape the last dot is held this long: a user who trails the dot still
#: points at its last part, and those rays pair with the held dot.
RELLOC_TAIL_S = 0.5
#: Pairs of one session kept for the final batch solve, per shape drawn (4 x the
#: shape's points: the IMU may deliver up to twice the tick rate, and the tail).
PAIRS_PER_SHAPE = 4
#: The streaming estimator runs the batch solve again every this many updates (0.5 s at
#: 50 Hz, a few milliseconds on the worker thread): a warm update keeps the lag its
#: start found on the first second of pairs.
REFRESH_EVERY = 25


@dataclass(frozen=True, slots=True)
class RellocPlan:
    """How the daemon runs relloc (the ``[relloc]`` keys of the same names)."""

    early_stop: bool
    max_loops: int
    settle_s: float
    settle_m: float
    settle_deg: float
    trigger: str
    trigger_window_s: float
    trigger_residual_deg: float
    trigger_hold_s: float
    live_lead_m: float = 0.0


@dataclass(frozen=True, slots=True)
class RellocRun:
    """What one relloc session did (the run's summary reads it). Times in seconds from
    the session's first pair; None where it never happened."""

    result: RellocResult
    pairs: int
    pair_set: PairSet
    """The pairs the batch solve decided on (rays in ``human``, dots in ``base_frame``)."""
    loops: int
    stopped_early: bool
    usable_after_s: float | None
    settled_after_s: float | None
    drawn_s: float
    """From the first pair to the last: how long the person followed."""
    duration_s: float
    updates: int
    update_p90_ms: float | None


class Settle:
    """Whether streaming estimates have settled (see the module docstring): push each
    estimate in order; True once settled."""

    def __init__(self, settle_s: float, settle_m: float, settle_deg: float) -> None:
        self._settle_s = settle_s
        self._settle_m = settle_m
        self._settle_rad = math.radians(settle_deg)
        self._history: deque[tuple[float, float, float, float]] = deque()

    def push(self, estimate: StreamingEstimate) -> bool:
        """Add ``estimate``; whether the estimates are settled now."""
        pose = estimate.pose
        if not estimate.usable or pose is None:
            self._history.clear()
            return False
        t = estimate.t_s
        self._history.append((t, pose.tx, pose.ty, pose.yaw))
        # Keep the newest entry at or before t - settle_s as the span's first.
        while len(self._history) > 1 and self._history[1][0] <= t - self._settle_s:
            self._history.popleft()
        if t - self._history[0][0] < self._settle_s:
            return False
        moved = max(math.hypot(x - pose.tx, y - pose.ty) for _, x, y, _ in self._history)
        turned = max(abs(wrap_angle(yaw - pose.yaw)) for *_, yaw in self._history)
        return moved <= self._settle_m and turned <= self._settle_rad


class ResidualTrigger:
    """The IROS 2019 trigger (see the module docstring): push each sliding-window
    estimate with how much of the window is filled (s); True once it fires."""

    def __init__(self, window_s: float, residual_deg: float, hold_s: float) -> None:
        self._window_s = window_s
        self._residual_deg = residual_deg
        self._hold_s = hold_s
        self._since: float | None = None

    def push(self, estimate: StreamingEstimate, filled_s: float) -> bool:
        """Add ``estimate``; whether relloc triggers now."""
        r = estimate.result
        good = (r.accepted and estimate.pose is not None and r.residual_deg < self._residual_deg
                and filled_s >= self._window_s)
        if not good:
            self._since = None
            return False
        if self._since is None:
            self._since = estimate.t_s
        return estimate.t_s - self._since >= self._hold_s


class StreamWorker:
    """Feeds a :class:`StreamingRelloc` on its own worker thread, in order.

    :meth:`push` (on the loop, never blocks) queues pairs; a task hands every queued
    pair to the thread in one batch and, back on the loop, gives each estimate to
    ``on_estimate`` in order. A cold start (the full batch solve) costs milliseconds,
    a warm update well under one: neither runs on the loop.
    """

    def __init__(self, estimator: StreamingRelloc,
                 on_estimate: Callable[[StreamingEstimate], None]) -> None:
        self._estimator = estimator
        self._on_estimate = on_estimate
        self._pending: list[tuple[float, FloatArray, FloatArray, FloatArray]] = []
        self._wake = asyncio.Event()
        self._executor = ThreadPoolExecutor(1, thread_name_prefix="relloc-stream")
        self._task = asyncio.get_running_loop().create_task(self._run(), name="relloc-stream")
        self.update_ms: list[float] = []

    def push(self, pairs: PairSet) -> None:
        """Queue ``pairs`` (rays in ``human``, dots in ``base_frame``)."""
        for k in range(len(pairs)):
            self._pending.append((float(pairs.t_s[k]), pairs.origins[k], pairs.directions[k],
                                  pairs.dots[k]))
        if self._pending:
            self._wake.set()

    async def _run(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            await self._wake.wait()
            self._wake.clear()
            batch, self._pending = self._pending, []
            estimates = await loop.run_in_executor(self._executor, self._push_all, batch)
            for estimate in estimates:
                if estimate.fitted:
                    self.update_ms.append(estimate.update_ms)
                self._on_estimate(estimate)

    def _push_all(self, batch: list[tuple[float, FloatArray, FloatArray, FloatArray]]
                  ) -> list[StreamingEstimate]:
        out = []
        for t_s, origin, direction, dot in batch:
            estimate = self._estimator.push(t_s, origin, direction, dot)
            if estimate is not None:
                out.append(estimate)
        return out

    async def close(self) -> None:
        """Stop; the thread finishes the batch it has and ends (also when the stream
        failed: its error is raised here, after the thread ended)."""
        self._task.cancel()
        try:
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        finally:
            await asyncio.to_thread(self._executor.shutdown, True)


async def collect_rays(robot: Robot, buffer: PairingBuffer) -> None:
    """Push every ray of the bracelet into ``buffer`` (``human``; a ray that misses the
    floor as a gap), until cancelled."""
    pointing = robot.models.pointing
    async for sample in robot.devices.imu.samples():
        ray = pointing.ray(sample.q_world_sensor)
        if isinstance(pointing.intersect(ray), Miss):
            buffer.push_ray(sample.stamp_ns, None, None)
        else:
            buffer.push_ray(sample.stamp_ns, ray.origin, ray.direction)


class _Session:
    """The collection shared by both triggers: the shape played from the tick, rays
    from the IMU, pairs as they form, the stream and its worker."""

    def __init__(self, robot: Robot, estimator: StreamingRelloc, loops: int | None) -> None:
        self.robot = robot
        shape = robot.models.relloc_shape
        self.n = len(shape)
        self.loops = loops
        held = loops if loops is not None else 1
        self.buffer = PairingBuffer(
            capacity=PAIRS_PER_SHAPE * self.n * max(held, 2) + 64,
            max_gap_s=2.5 / shape.rate_hz)
        # The dot path for the batch solve's lag search, as long as the buffer's.
        self.t_dots: deque[float] = deque(maxlen=self.buffer.capacity)
        self.p_dots: deque[FloatArray] = deque(maxlen=self.buffer.capacity)
        self.done: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        self.first_tick: int | None = None
        self.first_pair_s: float | None = None
        self.last_pair_s: float | None = None
        self.stop_requested = False
        self.shapes_started = 0
        self.usable_after_s: float | None = None
        self.listeners: list[Callable[[StreamingEstimate], None]] = []
        self._next_ns = 0
        self.worker = StreamWorker(estimator, self._on_estimate)
        self._collector: asyncio.Task[None] | None = None
        self._remove: Callable[[], None] | None = None
        self._claim: IntentClaim | None = None

    # --- on the loop ---------------------------------------------------------------

    def start(self) -> None:
        robot = self.robot
        self._collector = asyncio.get_running_loop().create_task(
            collect_rays(robot, self.buffer))
        self._claim = robot.claim("relloc")
        self._remove = robot.add_hook(self._play)
        robot.add_dot_listener(self._on_dot)

    def _play(self, tick: Tick, now_ns: int) -> None:
        robot, n, claim = self.robot, self.n, self._claim
        assert claim is not None  # the hook runs between start and finish
        shape = robot.models.relloc_shape
        if self.first_tick is None:
            self.first_tick = tick.index
        i = tick.index - self.first_tick  # a skipped tick skips its point: timing is kept
        end = None if self.loops is None else self.loops * n
        tail = round(RELLOC_TAIL_S * shape.rate_hz)
        robot.relloc_progress = (i % n, n) if end is None else (min(i, end), end)
        if self.stop_requested or (end is not None and i >= end + tail):
            claim.mark(None)
            if not self.done.done():
                self.done.set_result(None)
            return
        drawing = end is None or i < end
        if drawing:
            self.shapes_started = max(self.shapes_started, i // n + 1)
        claim.mark(Target.at(Frame.BASE, shape.points_base[i % n if drawing else n - 1]))
        self._pair()

    def _on_dot(self, stamp_ns: int, p_base: FloatArray) -> None:
        self.buffer.push_dot(stamp_ns, p_base)
        self.t_dots.append(stamp_ns / NS_PER_S)
        self.p_dots.append(p_base.copy())

    def _pair(self) -> None:
        """Pair the rays that have a dot on both sides now, and stream them."""
        new = self.buffer.pairs(since_ns=self._next_ns)
        if not len(new):
            return
        self._next_ns = round(float(new.t_s[-1]) * NS_PER_S) + 1
        if self.first_pair_s is None:
            self.first_pair_s = float(new.t_s[0])
        self.last_pair_s = float(new.t_s[-1])
        self.worker.push(new)

    def _on_estimate(self, estimate: StreamingEstimate) -> None:
        robot = self.robot
        robot.relloc_estimate = estimate
        if estimate.usable and self.usable_after_s is None and self.first_pair_s is not None:
            self.usable_after_s = estimate.t_s - self.first_pair_s
        now_ns = robot.clock_ns()
        for observer in robot.estimate_listeners:
            observer(estimate, now_ns)
        for listener in self.listeners:
            listener(estimate)

    def drawn_s(self) -> float:
        if self.first_pair_s is None or self.last_pair_s is None:
            return 0.0
        return round(self.last_pair_s - self.first_pair_s, 3)

    def since_first_s(self, t_s: float) -> float:
        return 0.0 if self.first_pair_s is None else t_s - self.first_pair_s

    async def finish(self) -> None:
        robot = self.robot
        if self._remove is not None:
            self._remove()
        robot.remove_dot_listener(self._on_dot)
        if self._claim is not None:
            self._claim.release()
        robot.relloc_progress = None
        if self._collector is not None:
            self._collector.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._collector
        await self.worker.close()

    async def solve(self, since_ns: int | None = None) -> tuple[PairSet, RellocResult]:
        """The batch solve on the pairs (since ``since_ns``), off the loop."""
        robot = self.robot
        pairs = self.buffer.pairs(since_ns=since_ns)
        t_dots, p_dots = np.asarray(self.t_dots), np.asarray(self.p_dots).reshape(-1, 3)
        if since_ns is not None:
            keep = t_dots >= since_ns / NS_PER_S - robot.models.solver.lag_max_s
            t_dots, p_dots = t_dots[keep], p_dots[keep]
        result = await submit_solve(pairs.origins, pairs.directions, pairs.dots, pairs.t_s,
                                    settings=robot.models.solver, fix_z_m=0.0,
                                    dot_path=(t_dots, p_dots))
        return pairs, result


def estimator_of(robot: Robot, window_s: float | None) -> StreamingRelloc:
    """The daemon's estimator: usable within the batch acceptance's sigma (what the
    daemon accepted after one shape before it streamed), the batch solve again every
    :data:`REFRESH_EVERY` updates so the lag follows the growing window."""
    settings = robot.models.solver
    return StreamingRelloc(settings, window_s=window_s, fix_z_m=0.0,
                           usable_sigma_m=settings.max_sigma_m, refresh_every=REFRESH_EVERY)


def _install(robot: Robot, pairs: PairSet, result: RellocResult, person: str) -> None:
    if result.accepted and result.pose is not None:
        fix = (RayFix.of(result, float(np.mean(pairs.origins[:, 2])))
               if robot.models.solver.correct_rays else None)
        robot.frames.set_relloc(result.pose, robot.clock_ns(), person=person, ray_fix=fix)
    robot.last_relloc = result
    for observer in robot.observers:
        observer.on_relloc(pairs, result, robot.clock_ns())
    _LOG.info("relloc", accepted=result.accepted, reason=result.reason.value,
              detail=result.detail, residual_deg=round(result.residual_deg, 2),
              pairs=result.n_pairs)


def _p90(values: list[float]) -> float | None:
    return round(float(np.percentile(values, 90)), 3) if values else None


def _reset_odometry(robot: Robot) -> None:
    robot.devices.base.reset_odometry()
    robot.frames.set_odometry(Pose2D(0.0, 0.0, 0.0))


async def relloc(robot: Robot, *, fixed: bool = False,
                 person: str = DEFAULT_PERSON) -> RellocResult:
    """One relloc of ``person`` on a button's start (see the module docstring). The robot
    must stand still; ``fixed`` draws the shape once, as the thesis' experiment (no early
    stop, no further loops). The session's figures are left in ``robot.last_relloc_run``."""
    plan = robot.models.relloc_plan
    early = plan.early_stop and not fixed
    loops = plan.max_loops if early else 1
    _reset_odometry(robot)
    session = _Session(robot, estimator_of(robot, None), loops)
    settle = Settle(plan.settle_s, plan.settle_m, plan.settle_deg)
    settled_after: list[float] = []
    started = time.monotonic()

    def watch(estimate: StreamingEstimate) -> None:
        if not early or settled_after:
            return
        if settle.push(estimate):
            settled_after.append(session.since_first_s(estimate.t_s))
            session.stop_requested = True
            _LOG.info("relloc settled", after_s=round(settled_after[0], 2),
                      sigma_m=round(max(estimate.result.sigma_tx_m,
                                        estimate.result.sigma_ty_m), 3))

    session.listeners.append(watch)
    session.start()
    try:
        await session.done
    finally:
        await session.finish()
    pairs, result = await session.solve()
    _install(robot, pairs, result, person)
    robot.last_relloc_run = RellocRun(
        result=result, pairs=len(pairs), pair_set=pairs, loops=session.shapes_started,
        stopped_early=bool(settled_after), usable_after_s=_round(session.usable_after_s),
        settled_after_s=_round(settled_after[0]) if settled_after else None,
        drawn_s=session.drawn_s(), duration_s=round(time.monotonic() - started, 3),
        updates=len(session.worker.update_ms), update_p90_ms=_p90(session.worker.update_ms))
    return result


async def relloc_on_residual(robot: Robot, *, person: str = DEFAULT_PERSON) -> RellocResult:
    """Relloc with no button (IROS 2019; see the module docstring): draws the shape until
    a person has followed it well enough for long enough, then solves on the window.
    Returns only then; the robot must stand still."""
    plan = robot.models.relloc_plan
    _reset_odometry(robot)
    session = _Session(robot, estimator_of(robot, plan.trigger_window_s), None)
    trigger = ResidualTrigger(plan.trigger_window_s, plan.trigger_residual_deg,
                              plan.trigger_hold_s)
    fired: list[float] = []
    started = time.monotonic()

    def watch(estimate: StreamingEstimate) -> None:
        if fired:
            return
        if trigger.push(estimate, session.since_first_s(estimate.t_s)):
            fired.append(estimate.t_s)
            session.stop_requested = True
            _LOG.info("relloc triggered", residual_deg=round(estimate.result.residual_deg, 2))

    session.listeners.append(watch)
    session.start()
    try:
        await session.done
    finally:
        await session.finish()
    since_ns = round((fired[0] - plan.trigger_window_s) * NS_PER_S)
    pairs, result = await session.solve(since_ns=since_ns)
    _install(robot, pairs, result, person)
    robot.last_relloc_run = RellocRun(
        result=result, pairs=len(pairs), pair_set=pairs, loops=session.shapes_started,
        stopped_early=True,
        usable_after_s=_round(session.usable_after_s),
        settled_after_s=_round(session.since_first_s(fired[0])),
        drawn_s=session.drawn_s(), duration_s=round(time.monotonic() - started, 3),
        updates=len(session.worker.update_ms), update_p90_ms=_p90(session.worker.update_ms))
    return result


def _round(value: float | None) -> float | None:
    return None if value is None else round(value, 3)
