"""devices.check on the real drivers against the simulators."""

from __future__ import annotations

from pathlib import Path

from laserturret.config.imu import ImuConfig
from laserturret.config.mobile_base import KobukiSimConfig, MobileBaseConfig, SimWorldConfig
from laserturret.config.servos import ServosConfig
from laserturret.devices.check import check_imu, check_mobile_base, check_servos
from laserturret.devices.dynamixel.driver import DynamixelServoBus
from laserturret.devices.dynamixel.profiles import AX12
from laserturret.devices.kobuki.driver import KobukiDriver
from laserturret.devices.metawear.client import MetaWearImu
from laserturret.sim.kobuki import KobukiSim
from laserturret.sim.metawear_board import MetaMotionR, ScriptedMotion
from laserturret.sim.servo_bus import SimServoBus

FAST_HEALTH = 0.1  # health read-back period (s): each joint read every 50 ms


async def test_servos_pass_and_move_back(tmp_path: Path) -> None:
    config = ServosConfig(backend="dynamixel", profile="ax12", health_period_s=FAST_HEALTH)
    async with SimServoBus(AX12, link=tmp_path / "dxl") as sim:
        bus = DynamixelServoBus(config, port=sim.path)
        await bus.start()
        try:
            start_goals = [s.goal_ticks for s in sim.servos]
            results = await check_servos(bus, config)
            end_goals = [s.goal_ticks for s in sim.servos]
        finally:
            await bus.close()
    assert [r.item for r in results] == ["pan temperature", "pan voltage", "tilt temperature",
                                         "tilt voltage", "pan move", "tilt move"]
    assert all(r.ok for r in results), results
    # Back where it read (inside the AX compliance margin of one tick).
    assert all(abs(a - b) <= 1 for a, b in zip(end_goals, start_goals, strict=True))
    assert max(len(h) for _, h in sim.sync_history) == 2
    assert len(sim.sync_history) >= 4


async def test_an_overheating_servo_fails_by_name(tmp_path: Path) -> None:
    config = ServosConfig(backend="dynamixel", profile="ax12", health_period_s=FAST_HEALTH)
    async with SimServoBus(AX12, link=tmp_path / "dxl") as sim:
        sim.servo(2).poke("present_temperature", 66)
        bus = DynamixelServoBus(config, port=sim.path)
        await bus.start()
        try:
            results = await check_servos(bus, config)
        finally:
            await bus.close()
    failed = [r for r in results if not r.ok]
    assert [r.item for r in failed] == ["tilt temperature"]
    assert "tilt servo id 2: 66 C" in failed[0].detail and "below 60 C" in failed[0].detail


async def test_kobuki_passes_then_a_cliff_fails(tmp_path: Path) -> None:
    for start, cliff_ok in (((0.0, 0.0, 0.0), True), ((3.5, -3.5, 0.0), False)):
        sim_cfg = KobukiSimConfig(world=SimWorldConfig(walls_m=(),
                                                       drops_m=((3.0, -4.0, 4.0, -2.5),)),
                                  start_pose=start)
        sim = KobukiSim(sim_cfg, link=tmp_path / "kobuki")
        await sim.start()
        base = KobukiDriver(MobileBaseConfig(sim=sim_cfg), sim.path)
        try:
            await base.start()
            results = {r.item: r for r in await check_mobile_base(base)}
        finally:
            await base.close()
            await sim.close()
        assert results["battery"].ok and results["beep"].ok and results["bumper"].ok
        assert results["cliff"].ok is cliff_ok, results["cliff"]
        assert sim.sounds == [3]  # the button sound, once
    assert "active" in results["cliff"].detail


async def test_bracelet_battery_rate_led_and_buzz() -> None:
    board = MetaMotionR(ScriptedMotion.still(), realtime=True, battery_pct=12)
    # Board time as the arrival clock: the measured rate is exact whatever the load.
    imu = MetaWearImu(ImuConfig(), board.transport_factory, clock_ns=lambda: board.now_ns)
    await imu.start()
    try:
        results = {r.item: r for r in await check_imu(imu, ImuConfig(), rate_samples=20)}
    finally:
        await imu.close()
    assert not results["battery"].ok and "12 %" in results["battery"].detail
    assert results["fusion rate"].ok and "50.0 Hz" in results["fusion rate"].detail
    assert results["led"].ok and results["buzz"].ok
    assert len(board.haptic_pulses) == 1
