"""The replay backends: the recording at its timing, the robot's commands counted."""

from __future__ import annotations

import math

import pytest

from laserturret.config.imu import ImuConfig
from laserturret.config.laser import LaserConfig
from laserturret.config.mobile_base import MobileBaseConfig
from laserturret.config.servos import ServosConfig
from laserturret.devices.imu import ButtonEvent, LinkState, OrientationSample
from laserturret.devices.mobile_base import Odometry, Pose2D
from laserturret.devices.servo_bus import BusState, JointHealth
from laserturret.errors import DeviceInitError, LimitError
from laserturret.runtime.replay.backends import (
    TAIL_PERIOD_S,
    ReplayContext,
    ReplayImu,
    ReplayLaser,
    ReplayMobileBase,
    ReplayServoBus,
)
from laserturret.runtime.replay.timeline import Timeline

MS = 1_000_000
START_NS = 7_000 * MS


class FakeClock:
    """The replay's clock, moved by the test."""

    def __init__(self) -> None:
        self.now_ns = START_NS

    def __call__(self) -> int:
        return self.now_ns


def _sample(t_ms: int, seq: int) -> OrientationSample:
    return OrientationSample((0.0, 0.0, math.sin(seq / 100), math.cos(seq / 100)), t_ms * MS,
                             seq, 1)


async def test_a_replay_backend_without_a_recording_refuses_to_start() -> None:
    imu = ReplayImu(ImuConfig(backend="replay"))
    with pytest.raises(DeviceInitError, match=r"imu\.backend = 'replay'.*laserturret replay"):
        await imu.start()


async def test_samples_are_the_delivered_ones_at_their_times_restamped() -> None:
    timeline = Timeline(imu=tuple(_sample(2 * k, k) for k in range(12)),
                        buttons=(ButtonEvent(True, 5 * MS),), end_ns=30 * MS)
    context = ReplayContext(timeline)
    imu = ReplayImu(ImuConfig(backend="replay", sample_rate_hz=50.0))
    context.attach(imu)
    samples, buttons = imu.samples(), imu.button_events()
    await imu.start()
    got = [await anext(samples) for _ in range(6)]
    press = await anext(buttons)
    await imu.close()
    assert [s.seq for s in got] == [0, 2, 4, 6, 8, 10]  # every 2nd of 100 Hz
    assert context.start_ns is not None
    assert [s.stamp_ns - context.start_ns for s in got] == [0, 4 * MS, 8 * MS, 12 * MS,
                                                             16 * MS, 20 * MS]
    assert press.pressed and press.stamp_ns == context.start_ns + 5 * MS
    assert [s async for s in samples] == [] and imu.link_state is LinkState.CLOSED


async def test_latest_follows_the_recorded_ticks_one_by_one() -> None:
    clock = FakeClock()
    # Recorded ticks every 20 ms; the recorded robot saw the newest sample at each.
    timeline = Timeline(imu=tuple(_sample(10 * k + 1, k) for k in range(20)),
                        ticks_ns=tuple((20 * k + 5) * MS for k in range(10)), end_ns=200 * MS)
    context = ReplayContext(timeline, clock_ns=clock)
    imu = ReplayImu(ImuConfig(backend="replay"))
    context.attach(imu)
    assert imu.latest() is None  # not started
    await imu.start()
    seen = []
    for t_ms in (0, 21, 39, 100, 121):  # a late tick, an early one, four skipped
        clock.now_ns = START_NS + t_ms * MS
        sample = imu.latest()
        assert sample is not None
        seen.append(sample.seq)
    # Recorded tick k at 20k + 5 ms saw sample 2k: one tick per call, none lost.
    assert seen == [0, 2, 4, 6, 8]
    await imu.close()


def _base(odometry: tuple[Odometry, ...], clock: FakeClock) -> ReplayMobileBase:
    context = ReplayContext(Timeline(odometry=odometry, end_ns=odometry[-1].stamp_ns),
                            clock_ns=clock)
    base = ReplayMobileBase(MobileBaseConfig(backend="replay"))
    context.attach(base)
    return base


async def test_a_reset_rebases_the_recorded_track_at_the_replays_moment() -> None:
    clock = FakeClock()
    track = (Odometry(0, Pose2D(0.0, 0.0, 0.0), 0.0, 0.0),
             Odometry(20 * MS, Pose2D(1.0, 1.0, math.pi / 2), 0.0, 0.0),
             Odometry(40 * MS, Pose2D(1.0, 1.5, math.pi / 2), 0.5, 0.0))
    base = _base(track, clock)
    await base.start()
    clock.now_ns = START_NS + 25 * MS
    odo = base.odometry
    assert odo is not None and odo.pose == Pose2D(1.0, 1.0, math.pi / 2)
    base.reset_odometry()
    clock.now_ns = START_NS + 45 * MS
    odo = base.odometry
    assert odo is not None and odo.stamp_ns == START_NS + 40 * MS
    # 0.5 m along +y of the track is 0.5 m forward of the pose at the reset.
    assert math.isclose(odo.pose.x_m, 0.5) and math.isclose(odo.pose.y_m, 0.0, abs_tol=1e-12)
    assert math.isclose(odo.pose.yaw_rad, 0.0, abs_tol=1e-12)
    await base.close()


async def test_past_the_recording_the_base_obeys_its_commands() -> None:
    base = _base((Odometry(0, Pose2D(0.0, 0.0, 0.0), 0.0, 0.0),), FakeClock())
    await base.start()
    base.command_velocity(0.5, 0.0)
    nxt = await base.next_odometry()  # the fake clock stands: no wait
    assert math.isclose(nxt.pose.x_m, 0.5 * TAIL_PERIOD_S)
    assert len(base.commands) == 1
    with pytest.raises(LimitError):
        base.command_velocity(math.nan, 0.0)
    await base.close()
    assert not base.connected


async def test_servos_take_commands_and_report_the_recorded_read_backs() -> None:
    clock = FakeClock()
    health = JointHealth(0.25, 31.0, 12.0, 0.1, 3 * MS)
    context = ReplayContext(Timeline(servos={"pan": (health,)}, end_ns=3 * MS),
                            clock_ns=clock)
    bus = ReplayServoBus(ServosConfig(backend="replay"))
    context.attach(bus)
    assert not bus.command(0.1, 0.2, 0).accepted  # not started
    await bus.start()
    clock.now_ns = START_NS + 5 * MS
    assert bus.command(0.1, 0.2, clock.now_ns).accepted
    assert not bus.command(math.inf, 0.2, clock.now_ns).accepted
    status = bus.status()
    assert status.state is BusState.STREAMING and status.sent == 1 and status.rejected == 1
    assert status.pan is not None and status.pan.position_rad == 0.25
    assert status.pan.stamp_ns == START_NS + 3 * MS and status.tilt is None
    await bus.close()
    assert bus.status().state is BusState.CLOSED


async def test_the_laser_switches_while_playing_and_is_off_after() -> None:
    laser = ReplayLaser(LaserConfig(backend="replay"))
    ReplayContext(Timeline()).attach(laser)
    await laser.start()
    laser.set(True)
    assert laser.is_on and laser.switchable and laser.switched_on == 1
    await laser.close()
    assert not laser.is_on
