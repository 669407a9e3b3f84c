"""The daemon end to end on the simulated world: every demo, a stop in every phase, a
device lost in every phase. Real drivers, real protocols, real time; nothing asserted
depends on how fast the machine is (every wait is bounded by the demo's own logic)."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from typing import Any

import pytest

from laserturret.config import Settings
from laserturret.devices.kobuki.codec import BaseControl
from laserturret.runtime.daemon import Daemon, RunOptions, RunReport
from laserturret.runtime.demos.machine import Transition
from laserturret.runtime.simulated import (
    SimulatedImu,
    SimulatedKobukiBase,
    SimulatedLaser,
    SimulatedServoBus,
)

#: A demo in the tests: a shorter shape and dwell, a quicker base, goals nearer.
FAST: dict[str, dict[str, Any]] = {
    "trajectory": {"duration_s": 3.0},
    "dwell": {"samples": 75},
    "mobile_base": {"max_speed_mps": 0.35, "max_omega_radps": 2.0},
    "sim": {"participant": {"goal_min_m": 1.0, "goal_max_m": 1.6}},
    "runtime": {"goal_timeout_s": 90.0, "reconnect_timeout_s": 60.0},
}


def fast_settings(**extra: dict[str, Any]) -> Settings:
    data: dict[str, Any] = {k: dict(v) for k, v in FAST.items()}
    for section, values in extra.items():
        data.setdefault(section, {}).update(values)
    return Settings(**data)


async def run_daemon(daemon: Daemon, *, when: Callable[[Transition], bool] | None = None,
                     then: Callable[[Daemon, asyncio.Event], Any] | None = None) -> RunReport:
    """Run ``daemon``; at the first transition that matches ``when``, call ``then``."""
    stop = asyncio.Event()
    pending: list[asyncio.Task[Any]] = []

    fired: list[Transition] = []

    def listener(t: Transition) -> None:
        # Once: the first transition that matches (a retried phase is not hit again).
        if when is not None and then is not None and not fired and when(t):
            fired.append(t)
            result = then(daemon, stop)
            if asyncio.iscoroutine(result):
                pending.append(asyncio.ensure_future(result))

    task = asyncio.ensure_future(daemon.run(stop))
    while daemon.machine is None and not task.done():
        await asyncio.sleep(0.01)
    if daemon.machine is not None:
        daemon.machine.add_listener(listener)
        listener(daemon.machine.history[0])  # the initial state counts too
    report = await task
    for p in pending:
        await p
    return report


def assert_safe(report: RunReport, daemon: Daemon) -> None:
    """After any run: the shutdown report and the simulators agree that all is safe."""
    assert report.shutdown is not None
    assert report.shutdown.base_stopped and report.shutdown.laser_off
    assert report.shutdown.turret_parked
    devices = daemon.devices
    assert isinstance(devices.base, SimulatedKobukiBase)
    assert devices.base.sim.command == BaseControl(0, 0)
    assert isinstance(devices.laser, SimulatedLaser) and not devices.laser.diode.on


async def test_go_to_goal_reaches_the_place_the_person_meant() -> None:
    daemon = Daemon(fast_settings(), RunOptions("go-to-goal", seed=3))
    report = await run_daemon(daemon)
    d = report.as_dict()
    assert report.success, d
    assert d["states"] == ["wait_button", "relloc", "wait_goal_point", "moving", "done"]
    assert d["relloc_accepted"] and d["relloc_position_error_m"] < 0.6
    # The base stops on the goal it was given, and (with the dot's feedback) on the place
    # the person meant, whatever the relloc error was.
    assert d["base_stop_error_m"] <= 0.05
    assert d["goal_error_m"] < 0.2
    # The dot marked the goal while the base drove, until the base covered it; that dot
    # came from the person's ray, so it kept no relloc live.
    assert d["beam_on_fraction"] >= 0.9
    assert "relloc_live_pairs" not in d
    assert d["cues"] == ["ready", "button", "relloc_done", "confirmed", "done"]
    assert set(d["phases_s"]) == {"wait_button", "relloc", "wait_goal_point", "moving", "done"}
    assert_safe(report, daemon)


@pytest.mark.parametrize(("demo", "final"), [
    ("relloc-mark", "marking_realloc"),
    ("follow-arm", "following_arm"),
    ("follow-trajectory", "following_kobuki_trajectory"),
    ("draw", "drawing"),
])
async def test_every_demo_runs_to_its_end(demo: str, final: str) -> None:
    daemon = Daemon(fast_settings(), RunOptions(demo, seed=2))
    report = await run_daemon(daemon)
    d = report.as_dict()
    assert report.success, d
    assert d["states"][-2:] == [final, "done"]
    if demo == "relloc-mark":
        assert d["mark_error_m"] is not None and d["mark_error_m"] < 0.6
    if demo == "follow-trajectory":
        assert d["base_stop_error_m"] <= 0.05 and d["goal_error_m"] < 0.25
    if demo in ("go-to-goal", "follow-trajectory"):
        # The goal marked while the base drives, up to the hand-over under the base.
        assert d["beam_on_fraction"] >= 0.9
    if demo == "follow-arm":
        assert d["beam_on_fraction"] >= 0.8
    if demo == "draw":
        assert d["beam_on_ticks"] > 50
    assert_safe(report, daemon)


#: The table set-up (thesis 3.3.2, docs/daemon.md): the turret 1 m up, the wall 2.5 m
#: ahead; and the default config's turret, 0.30 m up with the wall 3 m ahead.
TABLE = {"height_m": 1.0, "wall": {"point_m": [2.5, 0.0, 0.0], "normal": [-1.0, 0.0, 0.0]}}


@pytest.mark.parametrize(("turret", "seed"), [(TABLE, 2), ({}, 1)], ids=["table", "default"])
async def test_follow_arm_on_the_wall_keeps_the_dot_on_the_wall_where_they_point(
        turret: dict[str, Any], seed: int) -> None:
    settings = fast_settings(turret=turret)
    wall_x = settings.turret.wall.point_m[0]
    daemon = Daemon(settings, RunOptions("follow-arm", seed=seed, wall=True))
    seen: list[float] = []

    def watch(t: Transition) -> bool:
        return t.new == "following_arm"

    async def sample(d: Daemon, stop: asyncio.Event) -> None:
        while d.machine is not None and d.machine.state.value == "following_arm":
            if d.robot.beam.on and d.robot.beam.target_base is not None:
                seen.append(float(d.robot.beam.target_base[0]))
            await asyncio.sleep(0.05)

    report = await run_daemon(daemon, when=watch, then=sample)
    d = report.as_dict()
    # Success is the demo's purpose: the dot shown for most of the following.
    assert report.success, d
    assert d["beam_on_fraction"] >= 0.8
    assert d["cues"][-1] == "done"
    if not turret:
        # This person aims high: the dot starts above the low turret's reach on the wall;
        # they hear it, search, find the dot and steer it.
        assert "out_of_reach" in d["cues"], d
    # Wherever the beam went, it was on the wall, never beyond.
    assert seen and all(x <= wall_x + 1e-6 for x in seen)
    assert_safe(report, daemon)


@pytest.mark.parametrize("phase", ["wait_button", "relloc", "wait_goal_point", "moving"])
async def test_a_stop_in_any_phase_leaves_everything_safe(phase: str) -> None:
    daemon = Daemon(fast_settings(), RunOptions("go-to-goal", seed=3))

    async def stop_soon(d: Daemon, stop: asyncio.Event) -> None:
        await asyncio.sleep(0.5)
        stop.set()

    report = await run_daemon(daemon, when=lambda t: t.new == phase, then=stop_soon)
    assert report.interrupted and not report.success
    assert report.as_dict()["states"][-1] == phase
    assert_safe(report, daemon)


async def _unplug_servos(d: Daemon) -> None:
    assert isinstance(d.devices.servos, SimulatedServoBus)
    await d.devices.servos.sim.unplug()
    await asyncio.sleep(1.0)
    assert not d.robot.beam.on
    await d.devices.servos.sim.replug()


async def _drop_imu(d: Daemon) -> None:
    assert isinstance(d.devices.imu, SimulatedImu)
    d.devices.imu.board.drop_link()
    await asyncio.sleep(0.3)


async def _unplug_kobuki(d: Daemon) -> None:
    assert isinstance(d.devices.base, SimulatedKobukiBase)
    d.devices.base.sim.unplug()
    await asyncio.sleep(1.0)
    d.devices.base.sim.replug()


@pytest.mark.parametrize(("phase", "fault", "hold"), [
    ("wait_button", _unplug_kobuki, "device lost"),
    ("relloc", _unplug_servos, None),
    ("wait_goal_point", _drop_imu, "imu link lost"),
    ("moving", _drop_imu, "imu link lost"),
    ("moving", _unplug_kobuki, "device lost"),
])
async def test_a_lost_device_pauses_the_demo_which_then_resumes(
        phase: str, fault: Callable[[Daemon], Any], hold: str | None) -> None:
    daemon = Daemon(fast_settings(), RunOptions("go-to-goal", seed=3))

    async def inject(d: Daemon, stop: asyncio.Event) -> None:
        await asyncio.sleep(0.3)
        await fault(d)

    report = await run_daemon(daemon, when=lambda t: t.new == phase, then=inject)
    d = report.as_dict()
    assert report.success, d
    if hold is not None:
        assert d["base_holds"].get(hold, 0) >= 1, d["base_holds"]
    assert d["base_stop_error_m"] <= 0.05
    assert_safe(report, daemon)


async def test_the_simulated_world_is_seeded() -> None:
    a = Daemon(fast_settings(), RunOptions("go-to-goal", seed=5)).world
    b = Daemon(fast_settings(), RunOptions("go-to-goal", seed=5)).world
    c = Daemon(fast_settings(), RunOptions("go-to-goal", seed=6)).world
    assert a is not None and b is not None and c is not None
    assert a.plan == b.plan and a.scene.person_pose == b.scene.person_pose
    assert a.plan != c.plan
    assert math.dist(a.plan.goal_world, (0.0, 0.0)) >= 1.0


async def test_the_live_view_shows_a_running_demo() -> None:
    import json

    import websockets

    from laserturret.record import LiveServer
    from laserturret.record import channels as ch

    daemon = Daemon(fast_settings(record={"live_port": 0}),
                    RunOptions("draw", seed=1, loops=3, live=True))
    got: dict[str, Any] = {}

    async def watch(d: Daemon, stop: asyncio.Event) -> None:
        assert isinstance(d.sink, LiveServer) and d.sink.url is not None
        async with websockets.connect(d.sink.url,
                                      subprotocols=["foxglove.websocket.v1",
                                                    "foxglove.sdk.v1"]) as ws:
            advertised: set[str] = set()
            async with asyncio.timeout(30.0):
                while not {ch.DOT, ch.TRANSFORMS, ch.STATE, ch.LASER_TARGET} <= advertised:
                    frame = await ws.recv()
                    if isinstance(frame, str):
                        msg = json.loads(frame)
                        if msg["op"] == "advertise":
                            advertised |= {c["topic"] for c in msg["channels"]}
            got["advertised"] = advertised

    report = await run_daemon(daemon, when=lambda t: t.new == "drawing", then=watch)
    assert report.success
    assert {ch.DOT, ch.RAY, ch.ROBOT, ch.USER, ch.RELLOC_ESTIMATE, ch.PLANNED_PATH,
            ch.STATE, ch.TRANSFORMS} <= got["advertised"]


async def test_a_rejected_relloc_is_announced_retried_and_never_used() -> None:
    # A residual threshold no person meets: every estimate is rejected.
    settings = fast_settings(relloc={"threshold_deg": 0.01}, runtime={"relloc_attempts": 2})
    daemon = Daemon(settings, RunOptions("go-to-goal", seed=3))
    report = await run_daemon(daemon)
    d = report.as_dict()
    assert not report.success and "relloc rejected 2 times" in report.reason
    assert d["cues"].count("relloc_rejected") == 2 and "relloc_done" not in d["cues"]
    assert d["states"] == ["wait_button", "relloc", "wait_button", "relloc"]
    assert daemon.robot.frames.odom_in_human is None  # never installed
    assert_safe(report, daemon)
