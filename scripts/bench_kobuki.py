"""Kobuki benchmark: feedback parsing cost, command latency, go-to-goal vs the thesis PID.

Run: ``PYTHONPATH=src python scripts/bench_kobuki.py``. Prints one JSON line:

* ``packets_per_cpu_s``: default 50 Hz feedback packets (LEN 77/83) found, split into
  sub-payloads and turned into odometry per second of process CPU time, fed in the
  1024-byte chunks the serial transport reads;
* ``command_latency_p50_ms`` / ``_p99_ms``: from a controller's ``command_velocity``
  call to the Base Control bytes arriving at the simulator's end of the pty (an upper
  bound on "written to the port"), over every command of the :func:`go_to_goal` runs;
* ``goal_time_s`` / ``goal_final_error_m``: mean time per goal and worst distance at
  rest from the goal (simulator ground truth) for :func:`go_to_goal` with the default
  configuration over :data:`GOALS`; ``baseline_*``: the same for the thesis' plain PID
  (:func:`thesis_move2goal`). Both run on the same lock-step simulator, so times are
  simulated seconds.
"""

from __future__ import annotations

import asyncio
import json
import math
import statistics
import sys
import time
from collections.abc import Awaitable, Callable

from laserturret.config.mobile_base import KobukiSimConfig, MobileBaseConfig, SimWorldConfig
from laserturret.devices.kobuki.codec import (
    BasicSensorData,
    CliffSensor,
    Current,
    DockingIR,
    GeneralPurposeInput,
    InertialSensor,
    PacketFinder,
    RawGyro,
    decode_feedback,
    encode_packet,
)
from laserturret.devices.kobuki.driver import KobukiDriver
from laserturret.devices.kobuki.odometry import KobukiOdometry
from laserturret.log import configure_logging
from laserturret.runtime.control import GoalResult, go_to_goal, thesis_move2goal
from laserturret.sim.kobuki import KobukiSim, Pacing

#: Goals in ``odom`` after a reset: all around the robot, near and far.
GOALS: tuple[tuple[float, float], ...] = (
    (1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (-1.0, 1.0), (-1.0, 0.0), (-1.0, -1.0), (0.0, -1.0),
    (1.0, -1.0), (2.0, 0.5), (0.5, -2.0), (-1.5, 0.5), (0.3, 0.1),
)
PARSE_PACKETS = 20_000
#: The serial transport's read size.
CHUNK = 1024
#: Packets to wait after a goal run for the base to come to rest.
SETTLE_PACKETS = 25


def _stream(n: int) -> bytes:
    out = []
    for k in range(n):
        enc = (k * 117) & 0xFFFF
        gyro = RawGyro(k & 0xFF, ((1, 2, 3),) * (2 + k % 2))
        out.append(encode_packet(
            BasicSensorData((20 * k) & 0xFFFF, 0, 0, 0, enc, enc, 40, 40, 0, 0, 160, 0),
            DockingIR(0, 0, 0), InertialSensor((k * 7) % 36000 - 18000, 700),
            CliffSensor(1700, 1700, 1700), Current(3, 3), gyro,
            GeneralPurposeInput(0, (4095, 4095, 4095, 4095)),
        ))
    return b"".join(out)


def packets_per_cpu_s() -> float:
    data = _stream(PARSE_PACKETS)
    finder = PacketFinder()
    odo = KobukiOdometry()
    t0 = time.process_time()
    n = 0
    for i in range(0, len(data), CHUNK):
        for payload in finder.feed(data[i : i + CHUNK]):
            items = decode_feedback(payload).items
            basic, inertial = items[0], items[2]
            assert isinstance(basic, BasicSensorData) and isinstance(inertial, InertialSensor)
            odo.update(basic, inertial, n)
            n += 1
    dt = time.process_time() - t0
    assert n == PARSE_PACKETS
    return n / dt


GoalRun = Callable[[KobukiDriver, tuple[float, float]], Awaitable[GoalResult]]


async def run_goals(sim: KobukiSim, drv: KobukiDriver, run: GoalRun,
                    latencies: list[float]) -> tuple[float, float]:
    """Mean time per goal and worst final error (ground truth) over :data:`GOALS`."""
    original = drv.command_velocity
    sent_ns = 0

    def timed(v: float, w: float) -> None:
        nonlocal sent_ns
        # Lock-step: the simulator has read the previous command before it sent the
        # packet this one answers; that arrival minus the call is the latency.
        if sent_ns and sim.last_command_perf_ns > sent_ns:
            latencies.append((sim.last_command_perf_ns - sent_ns) / 1e6)
        sent_ns = time.perf_counter_ns()
        original(v, w)

    drv.command_velocity = timed  # type: ignore[method-assign, assignment]
    times, errors = [], []
    try:
        for goal in GOALS:
            await drv.next_odometry()
            drv.reset_odometry()
            o = sim.true_pose
            c, s = math.cos(o.yaw_rad), math.sin(o.yaw_rad)
            gx, gy = o.x_m + c * goal[0] - s * goal[1], o.y_m + s * goal[0] + c * goal[1]
            sent_ns = 0
            result = await run(drv, goal)
            for _ in range(SETTLE_PACKETS):
                await drv.next_odometry()
            t = sim.true_pose
            times.append(result.elapsed_s)
            errors.append(math.hypot(t.x_m - gx, t.y_m - gy))
    finally:
        drv.command_velocity = original  # type: ignore[method-assign]
    return statistics.fmean(times), max(errors)


async def goal_benchmark() -> dict[str, float]:
    sim_cfg = KobukiSimConfig(world=SimWorldConfig(walls_m=(), drops_m=()))
    cfg = MobileBaseConfig(sim=sim_cfg)
    sim = KobukiSim(sim_cfg, pacing=Pacing.LOCKSTEP)
    await sim.start()
    drv = KobukiDriver(cfg, sim.path, clock=sim.clock_ns)
    latencies: list[float] = []
    try:
        await drv.start()
        mine = await run_goals(sim, drv, lambda d, g: go_to_goal(d, g, cfg), latencies)
        base = await run_goals(sim, drv, thesis_move2goal, [])
    finally:
        await drv.close()
        await sim.close()
    q = statistics.quantiles(latencies, n=100)
    return {
        "command_latency_p50_ms": round(statistics.median(latencies), 4),
        "command_latency_p99_ms": round(q[98], 4),
        "goal_time_s": round(mine[0], 3),
        "goal_final_error_m": round(mine[1], 4),
        "baseline_goal_time_s": round(base[0], 3),
        "baseline_goal_final_error_m": round(base[1], 4),
    }


def main() -> None:
    configure_logging("json", "warning", stream=sys.stderr)
    result: dict[str, float] = {"packets_per_cpu_s": round(packets_per_cpu_s())}
    result.update(asyncio.run(goal_benchmark()))
    print(json.dumps(result))


if __name__ == "__main__":
    main()
