"""Runtime benchmark: a whole simulated go-to-goal on each event loop.

Run: ``.venv/bin/python scripts/bench_runtime.py``. Prints one JSON line with, for the
default loop (uvloop) and the other one (the standard asyncio loop), over one run of
``laserturret run go-to-goal`` with the default configuration:

* ``tick_lateness_p50_us`` / ``_p99_us`` / ``_max_us``: how late the 50 Hz tick woke
  (``time.perf_counter`` against its absolute deadline), over every tick of the run;
* ``overruns``: ticks skipped because the loop was a whole period behind;
* ``imu_to_command_p50_ms`` / ``_p99_ms``: while the dot follows the arm, from the IMU
  notification's arrival (the client's stamp) to the SyncWrite carrying the resulting
  goal arriving at the servo simulator's end of the pty (the bytes on the wire);
* ``cpu_percent``: CPU time of the whole process (the daemon *and* the simulators, the
  person and the world, which share it) per wall second, percent of one core.
"""

from __future__ import annotations

import asyncio
import json
import resource
import time
from typing import Any

import numpy as np

from laserturret.config import Settings
from laserturret.log import configure_logging
from laserturret.runtime.daemon import Daemon, RunOptions
from laserturret.runtime.loop import EventLoopName
from laserturret.runtime.loop import run as run_on_loop
from laserturret.runtime.simulated import SimulatedServoBus


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _wire_latency_ms(daemon: Daemon) -> np.ndarray:
    servos = daemon.devices.servos
    assert isinstance(servos, SimulatedServoBus)
    steered = np.asarray(daemon.robot.counters.steered_commands, dtype=np.int64).reshape(-1, 2)
    arrivals = np.asarray([stamp for stamp, _ in servos.sim.sync_history], dtype=np.int64)
    if not len(steered) or not len(arrivals):
        return np.zeros(0)
    commands = steered[:, 1]
    inside = arrivals[(arrivals >= commands[0]) & (arrivals <= commands[-1] + 20_000_000)]
    idx = np.searchsorted(commands, inside, side="right") - 1
    ok = idx >= 0
    return np.asarray((inside[ok] - steered[idx[ok], 0]) / 1e6)


async def _one(settings: Settings, seed: int) -> dict[str, Any]:
    daemon = Daemon(settings, RunOptions("go-to-goal", seed=seed))
    wall0, cpu0 = time.perf_counter(), _cpu_s()
    report = await daemon.run(asyncio.Event())
    wall, cpu = time.perf_counter() - wall0, _cpu_s() - cpu0
    lateness = daemon.robot.ticker.lateness_ns() / 1e3
    wire = _wire_latency_ms(daemon)
    return {
        "success": report.success,
        "ticks": len(lateness),
        "tick_lateness_p50_us": round(float(np.percentile(lateness, 50)), 1),
        "tick_lateness_p99_us": round(float(np.percentile(lateness, 99)), 1),
        "tick_lateness_max_us": round(float(lateness.max()), 1),
        "overruns": daemon.robot.ticker.overruns,
        "imu_to_command_p50_ms": round(float(np.percentile(wire, 50)), 3) if len(wire) else None,
        "imu_to_command_p99_ms": round(float(np.percentile(wire, 99)), 3) if len(wire) else None,
        "cpu_percent": round(100.0 * cpu / wall, 1),
        "run_s": round(wall, 1),
    }


def main() -> None:
    configure_logging("json", "error")
    settings = Settings()
    out: dict[str, Any] = {"default_loop": settings.loop.event_loop}
    loops: tuple[EventLoopName, ...] = ("uvloop", "asyncio")
    for name in loops:
        out[name] = run_on_loop(_one(settings, seed=3), name)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
