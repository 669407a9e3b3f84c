"""``laserturret run DEMO``: build the robot from the config, run one demo, shut down safely.

The same code runs on a laptop (every device simulated, a simulated world around them)
and on the robot as a systemd service (real devices): only the config differs. A stop
request (SIGINT/SIGTERM in the CLI) in any phase ends the demo; then the base is
stopped, the beam switched off, the turret parked and every device closed within
``runtime.shutdown_timeout_s``, and the last log event is ``shutdown``.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import Callable, Coroutine
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from laserturret.config import Settings
from laserturret.errors import ConfigError
from laserturret.geometry.trajectories import Trajectory, circle, infinity
from laserturret.log import get_logger
from laserturret.record import RecordSink, SinkStatus, run_file_name
from laserturret.runtime.assembly import Assembly, open_sink
from laserturret.runtime.demos import (
    draw,
    follow_arm,
    follow_trajectory,
    go_to_goal,
    relloc_mark,
)
from laserturret.runtime.demos.common import DemoOutcome
from laserturret.runtime.demos.machine import StateMachine, Transition
from laserturret.runtime.recording import RunRecorder
from laserturret.runtime.robot import DemoAborted, Devices, Robot, ShutdownReport
from laserturret.runtime.systemd import Notifier
from laserturret.runtime.world import SimTruth, SimWorld, build_world

if TYPE_CHECKING:
    from laserturret.fleet.node import FleetNode
    from laserturret.fleet.ros_publisher import RosPublisher

_LOG = get_logger("runtime.daemon")

#: The demos, by the name ``laserturret run`` takes.
DEMO_NAMES = ("relloc-mark", "follow-arm", "go-to-goal", "follow-trajectory", "draw")


@dataclass(frozen=True, slots=True)
class RunOptions:
    """What ``laserturret run`` was asked for beyond the config."""

    demo: str
    seed: int = 1
    wall: bool = False
    shape: str = "infinity"
    loops: int = 1
    repeat: bool = False
    """Run the demo again after it ends, until stopped (the service's way)."""
    record: str | None = None
    """Record every stream to this MCAP file (``[record] dir`` records without it)."""
    live: bool = False
    """Serve the Foxglove live view (``[record] live_host``/``live_port``)."""


@dataclass
class RunReport:
    """The summary of one run (``--json`` prints :meth:`as_dict`)."""

    demo: str
    success: bool
    interrupted: bool
    reason: str
    shutdown: ShutdownReport | None
    figures: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """A JSON-safe dict (non-finite numbers become null)."""
        out: dict[str, Any] = {"demo": self.demo, "success": self.success,
                               "interrupted": self.interrupted, "reason": self.reason}
        out.update(self.figures)
        if self.shutdown is not None:
            out["shutdown"] = {"base_stopped": self.shutdown.base_stopped,
                               "laser_off": self.shutdown.laser_off,
                               "turret_parked": self.shutdown.turret_parked}
        safe: dict[str, Any] = _json_safe(out)
        return safe


def _json_safe(value: Any) -> Any:
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


#: The shapes ``draw`` draws.
SHAPES = ("infinity", "circle")


def draw_shape(settings: Settings, shape: str) -> Trajectory:
    """The shape ``draw`` draws, centred on the relloc shape's centre."""
    t = settings.trajectory
    if shape == "circle":
        return circle(t.center_m, t.size_m / 2.0, t.duration_s, t.rate_hz)
    return infinity(t.center_m, t.size_m, t.duration_s, t.rate_hz)


def _demo_coroutine(robot: Robot, options: RunOptions, settings: Settings,
                    listen: list[Callable[[Transition], None]]
                    ) -> tuple[StateMachine[Any], Coroutine[Any, Any, DemoOutcome]]:
    if options.demo == "go-to-goal":
        m1 = StateMachine("go-to-goal", go_to_goal.State.WAIT_BUTTON, go_to_goal.TRANSITIONS,
                          listeners=listen)
        return m1, go_to_goal.run(robot, m1)
    if options.demo == "follow-trajectory":
        m2 = StateMachine("follow-trajectory", follow_trajectory.State.WAIT_BUTTON,
                          follow_trajectory.TRANSITIONS, listeners=listen)
        return m2, follow_trajectory.run(robot, m2)
    if options.demo == "relloc-mark":
        m3 = StateMachine("relloc-mark", relloc_mark.State.WAIT_BUTTON,
                          relloc_mark.TRANSITIONS, listeners=listen)
        return m3, relloc_mark.run(robot, m3)
    if options.demo == "follow-arm":
        m4 = StateMachine("follow-arm", follow_arm.State.WAIT_BUTTON, follow_arm.TRANSITIONS,
                          listeners=listen)
        return m4, follow_arm.run(robot, m4, wall=options.wall)
    m5 = StateMachine("draw", draw.State.DRAWING, draw.TRANSITIONS, listeners=listen)
    return m5, draw.run(robot, m5, shape=draw_shape(settings, options.shape),
                        loops=options.loops)


class Daemon:
    """One run of one demo on one robot (see the module docstring).

    Build it, then ``await run(stop)``; ``stop`` is set by the signal handlers.
    Construction builds the devices (not started; ``devices`` gives them instead, as
    replay does) and, when they are all simulated, the world around them. ``sink``
    records to a sink its caller owns instead of the ones the options ask for (it is
    not closed here: one sink for many runs, as scripts/soak_record.py does).
    """

    def __init__(self, settings: Settings, options: RunOptions, *,
                 notifier: Notifier | None = None, devices: Devices | None = None,
                 sink: RecordSink | None = None) -> None:
        if options.demo not in DEMO_NAMES:
            raise ValueError(f"unknown demo {options.demo!r}")
        self.settings = settings
        self.options = options
        #: The robot's share of the fleet (``[fleet] enabled``): session, presence, ROS 2.
        self.fleet: FleetNode | None = None
        if settings.imu.backend == "fleet" and not settings.fleet.enabled:
            raise ConfigError("imu.backend = 'fleet' takes a person's bracelet from the "
                              "fleet: set fleet.enabled = true (or use `fleet run`)")
        if settings.fleet.enabled:
            # Only a fleet robot loads Zenoh: a lone robot needs none of it.
            from laserturret.fleet.node import FleetNode  # noqa: PLC0415

            self.fleet = FleetNode(settings.fleet)
        self.assembly = Assembly(
            settings, devices=devices, context=self.fleet, notifier=notifier or Notifier(),
            make_world=lambda devs: build_world(settings, devs, options.demo, options.seed,
                                                wall=options.wall))
        self.devices: Devices = self.assembly.devices
        self.world: SimWorld | None = self.assembly.world
        self.truth = SimTruth(self.world) if self.world is not None else None
        self.robot: Robot = self.assembly.robot
        self.transitions: list[Transition] = []
        self.assembly.transition_listeners.append(self.transitions.append)
        self.machine: StateMachine[Any] | None = None
        self._given_sink = sink
        #: The recording's file (``--record``, or the one ``[record] dir`` gave), if any.
        self.record_path: str | None = None
        #: Demo runs completed (more than one with ``repeat``).
        self.runs = 0

    @property
    def sink(self) -> RecordSink | None:
        """What the run records to (None: not recorded)."""
        return self.assembly.sink

    @property
    def recorder(self) -> RunRecorder | None:
        """The recorder observing the robot (None: not recorded)."""
        return self.assembly.recorder

    async def run(self, stop: asyncio.Event) -> RunReport:
        """Start the devices, run the demo until it ends (with ``repeat``: again and again)
        or ``stop`` is set, then shut down.

        Raises:
            DeviceError: a device did not start (nothing is left running).
        """
        started = time.monotonic()
        self._open_recording()
        try:
            if self.fleet is not None:
                await self.fleet.open()
        except BaseException:
            if self.fleet is not None:
                self.fleet.close()
            await self.assembly.close_recording()
            raise
        try:
            await self.assembly.start()
        except BaseException:
            if self.fleet is not None:
                self.fleet.close()
            raise
        ros: RosPublisher | None = None
        tick: asyncio.Future[Any] | None = None
        demo: asyncio.Future[Any] | None = None
        stopper: asyncio.Future[Any] | None = None
        outcome: DemoOutcome | None = None
        interrupted = False
        reason = ""
        try:
            ros = self.fleet.join(self.robot) if self.fleet is not None else None
            if ros is not None:
                self.robot.observers.append(ros)
            self.assembly.start_world()
            tick = running = asyncio.ensure_future(self.robot.run())
            stopper = stopping = asyncio.ensure_future(stop.wait())
            while True:
                listen = list(self.assembly.transition_listeners)
                if ros is not None:
                    listen.append(ros.on_transition)
                machine, coroutine = _demo_coroutine(self.robot, self.options, self.settings,
                                                     listen)
                self.machine = machine
                if ros is not None:
                    ros.machine = machine
                if self.recorder is not None:  # the state it starts in, on /state too
                    self.recorder.on_transition(machine.history[0])
                if self.truth is not None:
                    machine.add_listener(self.truth.on_transition)
                demo = asyncio.ensure_future(coroutine)
                await asyncio.wait([running, demo, stopping],
                                   return_when=asyncio.FIRST_COMPLETED)
                if not demo.done():
                    break
                try:
                    outcome = demo.result()
                    reason = outcome.reason
                except DemoAborted as err:
                    outcome = err.outcome if isinstance(err.outcome, DemoOutcome) else None
                    reason = str(err)
                    _LOG.error("demo aborted", reason=reason)
                self.runs += 1
                if not self.options.repeat or stop.is_set() or running.done():
                    break
                if self.world is not None:
                    await self.world.next_run()
            if running.done() and not demo.done():
                reason = f"the tick stopped: {running.exception()!r}"
                _LOG.error("tick died", error=reason)
            elif stop.is_set() and not demo.done():
                interrupted, reason = True, "stopped by signal"
        finally:
            for t in (tick, demo, stopper):
                if t is not None:
                    t.cancel()
                    with contextlib.suppress(asyncio.CancelledError, Exception):
                        await t
            shutdown = await self.assembly.shutdown()
            if self.fleet is not None:
                self.fleet.close()
            await self.assembly.close_recording()
        figures = self._figures(outcome, time.monotonic() - started)
        figures["runs"] = self.runs
        if self.fleet is not None:
            figures["fleet"] = self.fleet.figures()
        if self.sink is not None:
            st = self.sink.stats()
            # A failed sink (disk full, port lost) leaves a truncated file: incomplete.
            figures["recording"] = {"path": self.record_path,
                                    "status": st.status.value,
                                    "complete": st.status is not SinkStatus.FAILED,
                                    "written": st.written, "dropped": st.dropped,
                                    "error": st.error}
        success = outcome is not None and outcome.success
        return RunReport(self.options.demo, success, interrupted, reason, shutdown, figures)

    def _open_recording(self) -> None:
        if self._given_sink is not None:
            self.assembly.record(self._given_sink, owned=False)
            return
        path = self.options.record
        if path is None and self.settings.record.dir:
            path = str(run_file_name(self.settings.record.dir, self.options.demo))
        self.record_path = path
        opts = self.options
        meta = {"config": self.settings.model_dump_json(), "demo": opts.demo,
                "seed": str(opts.seed), "wall": str(opts.wall).lower(),
                "shape": opts.shape, "loops": str(opts.loops)}
        if path is not None and self.settings.fleet.enabled:
            # Which certificate this robot ran with (names, never its key).
            from laserturret.fleet.security import certificate_ids  # noqa: PLC0415

            meta.update(certificate_ids(self.settings.fleet))
        sink = open_sink(self.settings, path, meta, live=opts.live)
        if sink is not None:
            self.assembly.record(sink)

    def _figures(self, outcome: DemoOutcome | None, total_s: float) -> dict[str, Any]:
        robot = self.robot
        stats = robot.tick_stats()
        lat = np.asarray([c - s for s, c in robot.counters.steered_commands],
                         dtype=np.float64) / 1e6
        fig: dict[str, Any] = {
            "phases_s": self.machine.phases_s() if self.machine is not None else {},
            "total_s": round(total_s, 3),
            "states": [t.new for t in self.machine.history] if self.machine else [],
            "tick_overruns": stats.overruns,
            "tick_lateness_p99_ms": round(stats.lateness_p99_ms, 3),
            "loop_stalls": robot.counters.stalls,
            "base_holds": dict(robot.counters.holds),
            "imu_to_command_p50_ms": round(float(np.percentile(lat, 50)), 3) if len(lat) else None,
            "imu_to_command_p99_ms": round(float(np.percentile(lat, 99)), 3) if len(lat) else None,
            "cues": [c.value for c in robot.feedback.history],
            "simulated": self.world is not None,
        }
        if outcome is None:
            return fig
        r = outcome.relloc
        if self.options.demo == "draw":
            fig.update(outcome.figures)
            return fig
        fig.update({
            "relloc_accepted": None if r is None else r.accepted,
            "relloc_reason": None if r is None else r.reason.value,
            "relloc_attempts": outcome.relloc_attempts,
            "relloc_residual_deg": None if r is None else round(r.residual_deg, 3),
            "relloc_lag_s": None if r is None else round(r.lag_s, 3),
            "relloc_pairs": None if r is None else r.n_pairs,
            # The height the person points from, estimated with the pose (thesis 5.2.2:
            # body measures from the system itself); on floor targets mostly its prior.
            "origin_height_m": None if r is None else round(r.origin_height_m, 3),
            "origin_height_sigma_m": None if r is None else round(r.sigma_origin_height_m, 3),
            "relloc_pitch_offset_deg": None if r is None
            else round(math.degrees(r.pitch_offset_rad), 3),
            # Whether the person's later rays are changed as the relloc fitted them.
            "rays_corrected": robot.frames.ray_fix_of() is not None,
        })
        run = robot.last_relloc_run
        if run is not None:
            fig.update({
                "relloc_time_to_usable_s": run.usable_after_s,
                "relloc_settled_after_s": run.settled_after_s,
                "relloc_stopped_early": run.stopped_early,
                "relloc_loops": run.loops,
                "relloc_drawn_s": run.drawn_s,
                "relloc_duration_s": run.duration_s,
                "relloc_stream_updates": run.updates,
                "relloc_update_p90_ms": run.update_p90_ms,
            })
        if self.truth is not None:
            fig.update(self.truth.relloc_errors(r))
            if self.truth.mark_error_m is not None:
                fig["mark_error_m"] = self.truth.mark_error_m
        if outcome.goal_odom is not None:
            fig["goal_odom_m"] = [round(v, 4) for v in outcome.goal_odom]
        if outcome.drive is not None:
            fig["base_stop_error_m"] = round(outcome.drive.distance_m, 4)
            fig["drive_s"] = round(outcome.drive.elapsed_s, 3)
            if self.truth is not None:
                fig["goal_error_m"] = self.truth.goal_error_m(outcome)
        if outcome.path_odom:
            fig["path_points"] = len(outcome.path_odom)
        live = outcome.live
        if live is not None:
            fig.update({"relloc_live_pairs": live.pairs, "relloc_live_updates": live.updates,
                        "relloc_live_installed": live.installed})
            if self.truth is not None:
                # The estimate the drive left installed (the relloc's if none of its own
                # was), against the same truth.
                errors = self.truth.relloc_errors(
                    r if live.estimate is None else live.estimate.result)
                fig.update({f"relloc_live_{k.removeprefix('relloc_')}": v
                            for k, v in errors.items()})
        fig.update(outcome.figures)
        return fig
