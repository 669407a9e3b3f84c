"""Hardware self-checks on started devices: each result names what was tried and what came back.

The checks take the role objects (:class:`~laserturret.devices.servo_bus.ServoBus`,
:class:`~laserturret.devices.mobile_base.MobileBase`, :class:`~laserturret.devices.imu.Imu`)
already started, whatever their backend, and never leave them changed: a joint moved for
its read-back is moved back, the LED goes off again. Waits are bounded by
``timeout_s``; time comes from the devices' own stamps.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass

from laserturret.config.imu import ImuConfig
from laserturret.config.servos import JointConfig, ServosConfig
from laserturret.devices.dynamixel.profiles import get_profile
from laserturret.devices.imu import Imu, LedPattern
from laserturret.devices.mobile_base import BaseSound, MobileBase
from laserturret.devices.servo_bus import JointHealth, ServoBus
from laserturret.errors import DeviceError

#: Size of the check move of each joint: small enough for any mounting, big enough to
#: be many ticks (34 on an MX-64, 10 on an AX-12).
MOVE_DEG = 3.0
#: Read-back counts as arrived within this: the AX compliance margin plus slack.
POSITION_TOLERANCE_DEG = 1.0
#: A servo this close to its own shutdown temperature will not last a session.
OVERHEAT_MARGIN_C = 10.0
#: Kobuki battery below this is "low" (the base itself warns at 13.2 V; full is 16.7 V).
KOBUKI_LOW_BATTERY_V = 13.2
#: Bracelet battery below this may not last a session.
BRACELET_LOW_BATTERY_PCT = 20
#: Fusion rate must reach this fraction of the configured sample rate.
FUSION_RATE_FRACTION = 0.8
#: Samples over which the fusion rate is measured (one second at 50 Hz).
FUSION_RATE_SAMPLES = 50
#: Default bound on every wait of a check.
CHECK_TIMEOUT_S = 10.0
#: Poll period while waiting for a fresh read-back.
POLL_S = 0.02


@dataclass(frozen=True, slots=True)
class CheckResult:
    """One check of one device: ``detail`` says what was tried and what came back."""

    device: str
    item: str
    ok: bool
    detail: str


async def _poll(condition: Callable[[], bool], timeout_s: float) -> bool:
    """Whether ``condition`` became true within ``timeout_s``."""
    try:
        async with asyncio.timeout(timeout_s):
            while not condition():
                await asyncio.sleep(POLL_S)
    except TimeoutError:
        return False
    return True


# --- servos ------------------------------------------------------------------------------


def _joint_health(bus: ServoBus, joint: str) -> JointHealth | None:
    status = bus.status()
    health: JointHealth | None = status.pan if joint == "pan" else status.tilt
    return health


async def check_servos(bus: ServoBus, config: ServosConfig, *,
                       timeout_s: float = CHECK_TIMEOUT_S,
                       clock_ns: Callable[[], int] = time.monotonic_ns) -> list[CheckResult]:
    """Temperature and voltage of both joints, then a small move of each and back."""
    profile = get_profile(config.profile)
    max_temp_c = profile.reg("temperature_limit").default - OVERHEAT_MARGIN_C
    v_lo = profile.reg("min_voltage_limit").default / 10.0
    v_hi = profile.reg("max_voltage_limit").default / 10.0
    results: list[CheckResult] = []
    joints: dict[str, JointConfig] = {"pan": config.pan, "tilt": config.tilt}
    if not await _poll(lambda: all(_joint_health(bus, j) for j in joints), timeout_s):
        status = bus.status()
        return [CheckResult("servos", "read-back", False,
                            f"no health read-back of both joints within {timeout_s} s "
                            f"(state {status.state.value}, last error: {status.last_error})")]
    for name, joint in joints.items():
        h = _joint_health(bus, name)
        assert h is not None
        who = f"{name} servo id {joint.id}"
        results.append(CheckResult(
            "servos", f"{name} temperature", h.temperature_c < max_temp_c,
            f"{who}: {h.temperature_c:.0f} C (must stay below {max_temp_c:.0f} C, "
            f"{OVERHEAT_MARGIN_C:.0f} C under the {profile.title} shutdown limit)"))
        results.append(CheckResult(
            "servos", f"{name} voltage", v_lo <= h.voltage_v <= v_hi,
            f"{who}: {h.voltage_v:.1f} V (the {profile.title} runs on {v_lo:.1f}-{v_hi:.1f} V)"))
    for name in joints:
        results.append(await _move_and_back(bus, name, joints, timeout_s, clock_ns))
    return results


def _positions(bus: ServoBus, joints: dict[str, JointConfig]) -> dict[str, float]:
    """Where the joints are, inside their soft limits (a joint parked at a limit may read
    a tick beyond it; commanding that would only be clamped)."""
    status = bus.status()
    assert status.pan is not None and status.tilt is not None
    here = {"pan": status.pan.position_rad, "tilt": status.tilt.position_rad}
    return {name: min(max(here[name], math.radians(j.min_deg)), math.radians(j.max_deg))
            for name, j in joints.items()}


async def _goto(bus: ServoBus, name: str, goal: dict[str, float], timeout_s: float,
                clock_ns: Callable[[], int]) -> JointHealth | None:
    """Command ``goal``; the first fresh read-back of ``name`` near it, else the last one."""
    sent_ns = clock_ns()
    bus.command(goal["pan"], goal["tilt"], sent_ns)
    tolerance = math.radians(POSITION_TOLERANCE_DEG)

    def arrived() -> bool:
        h = _joint_health(bus, name)
        return (h is not None and h.stamp_ns > sent_ns
                and abs(h.position_rad - goal[name]) <= tolerance)

    await _poll(arrived, timeout_s)
    return _joint_health(bus, name)


async def _move_and_back(bus: ServoBus, name: str, joints: dict[str, JointConfig],
                         timeout_s: float, clock_ns: Callable[[], int]) -> CheckResult:
    joint = joints[name]
    start = _positions(bus, joints)
    step = math.radians(MOVE_DEG)
    # Move toward the middle of the soft range, so the check never meets a limit.
    middle = math.radians((joint.min_deg + joint.max_deg) / 2.0)
    moved = dict(start)
    moved[name] = start[name] + (step if start[name] <= middle else -step)
    tolerance = math.radians(POSITION_TOLERANCE_DEG)
    tried = (f"{name} servo id {joint.id}: moved from {math.degrees(start[name]):.1f} deg "
             f"to {math.degrees(moved[name]):.1f} deg and back")
    there = await _goto(bus, name, moved, timeout_s, clock_ns)
    back = await _goto(bus, name, start, timeout_s, clock_ns)
    ok = (there is not None and back is not None
          and abs(there.position_rad - moved[name]) <= tolerance
          and abs(back.position_rad - start[name]) <= tolerance)
    got = ", ".join(f"{math.degrees(h.position_rad):.1f} deg" if h is not None else "nothing"
                    for h in (there, back))
    return CheckResult("servos", f"{name} move", ok, f"{tried}; read back {got}")


# --- mobile base -------------------------------------------------------------------------


async def check_mobile_base(base: MobileBase, *, timeout_s: float = CHECK_TIMEOUT_S
                            ) -> list[CheckResult]:
    """Battery, a short beep, and bumpers, cliffs and wheel drops all clear."""
    if not await _poll(lambda: base.sensors is not None, timeout_s):
        return [CheckResult("mobile base", "sensors", False,
                            f"no sensor packet within {timeout_s} s")]
    s = base.sensors
    assert s is not None
    results = [CheckResult("mobile base", "battery", s.battery_v >= KOBUKI_LOW_BATTERY_V,
                           f"{s.battery_v:.1f} V (low below {KOBUKI_LOW_BATTERY_V} V; "
                           "charge it if low)")]
    try:
        base.play_sound(BaseSound.BUTTON)
        results.append(CheckResult("mobile base", "beep", True,
                                   "button sound sent (listen for it)"))
    except DeviceError as err:
        results.append(CheckResult("mobile base", "beep", False, f"button sound: {err}"))
    for item, value in (("bumper", s.bumper), ("cliff", s.cliff), ("wheel drop", s.wheel_drop)):
        clear = not value
        what = "clear" if clear else f"{value!r} active (free it before driving)"
        results.append(CheckResult("mobile base", item, clear, f"{item} sensors: {what}"))
    return results


# --- bracelet ----------------------------------------------------------------------------


async def _measure_rate_hz(imu: Imu, samples: int) -> float:
    stamps: list[int] = []
    async for sample in imu.samples():
        stamps.append(sample.stamp_ns)
        if len(stamps) >= samples:
            break
    return (len(stamps) - 1) / ((stamps[-1] - stamps[0]) * 1e-9) if stamps[-1] > stamps[0] \
        else 0.0


async def _try(device: str, item: str, what: str, action: Awaitable[str]) -> CheckResult:
    try:
        return CheckResult(device, item, True, f"{what}: {await action}")
    except (DeviceError, TimeoutError) as err:
        return CheckResult(device, item, False, f"{what}: {err or type(err).__name__}")


async def check_imu(imu: Imu, config: ImuConfig, *, timeout_s: float = CHECK_TIMEOUT_S,
                    rate_samples: int = FUSION_RATE_SAMPLES) -> list[CheckResult]:
    """Battery, fusion rate, an LED blink and a buzz."""
    results: list[CheckResult] = []
    try:
        async with asyncio.timeout(timeout_s):
            battery = await imu.read_battery()
        results.append(CheckResult(
            "bracelet", "battery", battery.charge_pct >= BRACELET_LOW_BATTERY_PCT,
            f"{battery.charge_pct} % ({battery.voltage_v:.2f} V; low below "
            f"{BRACELET_LOW_BATTERY_PCT} %)"))
    except (DeviceError, TimeoutError) as err:
        results.append(CheckResult("bracelet", "battery", False,
                                   f"battery read: {err or 'no answer'}"))
    want = config.sample_rate_hz * FUSION_RATE_FRACTION
    try:
        async with asyncio.timeout(timeout_s):
            rate = await _measure_rate_hz(imu, rate_samples)
        results.append(CheckResult(
            "bracelet", "fusion rate", rate >= want,
            f"{rate:.1f} Hz over {rate_samples} samples (configured "
            f"{config.sample_rate_hz:g} Hz, at least {want:g} Hz needed)"))
    except TimeoutError:
        results.append(CheckResult("bracelet", "fusion rate", False,
                                   f"fewer than {rate_samples} samples in {timeout_s} s"))

    async def blink() -> str:
        await imu.set_led(LedPattern.CONNECTED)
        return "green blinks sent (look for them)"

    async def buzz() -> str:
        await imu.haptic_pulse()
        return "pulse sent (feel for it)"

    results.append(await _try("bracelet", "led", "LED", blink()))
    results.append(await _try("bracelet", "buzz", "vibration motor", buzz()))
    return results
