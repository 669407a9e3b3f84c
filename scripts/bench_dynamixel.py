"""Benchmark: no-ack SyncWrite streaming through the simulated servo bus.

Prints one JSON line:

* ``max_rate_hz``: highest command rate (of RATES_HZ) sustained for RUN_S with no command
  superseded, dropped, late (on the wire later than one period after the call) or
  missing at the simulator;
* ``bytes_per_tick``: bytes of one SyncWrite carrying both goals;
* ``bus_occupancy_50hz``: fraction of a 1 Mbit/s bus those bytes take at 50 Hz;
* ``loop_stall_p99_us``: 99th percentile of the time ``command()`` holds the event loop.
* ``loop_turn_p99_us`` / ``loop_turn_idle_p99_us``: 99th percentile of one ``command()``
  plus the two loop turns after it, at 50 Hz, against the same two turns with no command:
  what the worker thread's wake-up and GIL use cost the loop beyond the call itself.

The simulator runs as its own process (``laserturret sim servos``), as hardware would be
outside ours; the driver's worker runs in its thread and the ticks on the main loop, as
in the daemon. A fresh simulator per run counts the SyncWrites that arrived. Each rate
gets up to ATTEMPTS runs (best of, for a shared machine); the stall percentile is taken
over the clean runs.
Usage: ``PYTHONPATH=src python scripts/bench_dynamixel.py [--profile mx64-p2]``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

RATES_HZ = (50, 100, 250, 500, 750, 1000, 2000, 4000)
# Each rate runs this long (and at least MIN_COMMANDS commands).
RUN_S = 1.0
MIN_COMMANDS = 200
# The machine is shared: a rate counts as sustained if one of this many runs is clean.
ATTEMPTS = 3
# Time for the last SyncWrite to reach the simulator after a run.
SETTLE_S = 0.2
# The simulator process must be up within this time.
SIM_START_TIMEOUT_S = 20.0
# Samples of the loop-turn probe (10 s at 50 Hz).
TURN_SAMPLES = 500
# Servos and adapter at 1 Mbit/s (thesis 2.1.4; the occupancy figure assumes it too).
BUS_BPS = 1_000_000
BITS_PER_BYTE = 10


def _sync_write_bytes(profile_key: str) -> int:
    from laserturret.devices.dynamixel.codec import (
        BROADCAST_ID,
        Inst,
        Instruction,
        encode_instruction,
        sync_write_params,
    )
    from laserturret.devices.dynamixel.profiles import get_profile

    p = get_profile(profile_key)
    goal = p.goal_position
    params = sync_write_params(p.protocol, goal.address, goal.size,
                               {1: bytes(goal.size), 2: bytes(goal.size)})
    return len(encode_instruction(Instruction(p.protocol, BROADCAST_ID, Inst.SYNC_WRITE,
                                              params)))


def _start_sim(profile_key: str, link: Path) -> subprocess.Popen[str]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "laserturret", "--log-format", "json", "sim", "servos",
         "--profile", profile_key, "--link", str(link), "--baud", str(BUS_BPS)],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=os.environ.copy())
    deadline = time.monotonic() + SIM_START_TIMEOUT_S
    while not link.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            raise RuntimeError(f"simulator did not start: {proc.communicate()[1]}")
        time.sleep(0.02)
    return proc


def _stop_sim(proc: subprocess.Popen[str]) -> int:
    """Stop the simulator; return the number of SyncWrites it received."""
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=SIM_START_TIMEOUT_S)
    for line in err.splitlines():
        if line.startswith("{"):
            event = json.loads(line)
            if event.get("event") == "sim servo bus stopped":
                return int(event["sync_writes"])
    raise RuntimeError(f"no statistics from the simulator: {err}")


async def _loop_turns(n: int, period_s: float, before: Callable[[], object]) -> list[int]:
    """Durations (ns) of ``before()`` plus two loop turns, once a period, ``n`` times."""
    out = []
    for _ in range(n):
        await asyncio.sleep(period_s)
        t0 = time.perf_counter_ns()
        before()
        await asyncio.sleep(0)
        await asyncio.sleep(0)
        out.append(time.perf_counter_ns() - t0)
    return out


def _p99_us(values_ns: list[int]) -> float:
    ordered = sorted(values_ns)
    return ordered[int(0.99 * (len(ordered) - 1))] / 1000 if ordered else math.nan


async def _loop_turn_figures(profile_key: str, link: Path) -> tuple[float, float]:
    """(with commands, idle) p99 of the loop-turn probe at 50 Hz, in microseconds."""
    from laserturret.config.servos import ServosConfig
    from laserturret.devices.dynamixel.driver import DynamixelServoBus

    proc = _start_sim(profile_key, link)
    try:
        cfg = ServosConfig(profile=profile_key, baud=BUS_BPS)  # type: ignore[arg-type]
        bus = DynamixelServoBus(cfg, port=str(link))
        await bus.start()
        try:
            idle = await _loop_turns(TURN_SAMPLES, 0.02, lambda: None)
            k = iter(range(TURN_SAMPLES))
            busy = await _loop_turns(TURN_SAMPLES, 0.02, lambda: bus.command(
                0.3 * math.sin(next(k) / 50), 0.7, time.monotonic_ns()))
        finally:
            await bus.close()
    finally:
        _stop_sim(proc)
    return _p99_us(busy), _p99_us(idle)


async def _run_rate(profile_key: str, link: Path, rate_hz: int,
                    stalls_ns: list[int]) -> bool:
    from laserturret.config.servos import ServosConfig
    from laserturret.devices.dynamixel.driver import DynamixelServoBus

    period_ns = round(1e9 / rate_hz)
    n = max(MIN_COMMANDS, round(rate_hz * RUN_S))
    proc = _start_sim(profile_key, link)
    try:
        cfg = ServosConfig(profile=profile_key, baud=BUS_BPS)  # type: ignore[arg-type]
        bus = DynamixelServoBus(cfg, port=str(link), late_after_ns=period_ns)
        await bus.start()
        try:
            start = time.monotonic_ns() + period_ns
            for k in range(n):
                delay = (start + k * period_ns - time.monotonic_ns()) * 1e-9
                await asyncio.sleep(max(0.0, delay))
                pan = 0.5 * math.sin(2 * math.pi * k / n)
                tilt = 0.6 + 0.2 * math.cos(2 * math.pi * k / n)
                t0 = time.perf_counter_ns()
                bus.command(pan, tilt, time.monotonic_ns())
                stalls_ns.append(time.perf_counter_ns() - t0)
            await asyncio.sleep(SETTLE_S)
            st = bus.status()
        finally:
            await bus.close()
    finally:
        # Minus the one SyncWrite that parks the joints at close.
        received = _stop_sim(proc) - 1
    ok = st.sent == n and st.superseded == 0 and st.late == 0 and st.dropped == 0
    print(f"rate {rate_hz} Hz: sent {st.sent}/{n}, received {received}, superseded "
          f"{st.superseded}, late {st.late}", file=sys.stderr)
    return ok and received == n


async def _bench(profile_key: str) -> dict[str, object]:
    max_rate = 0
    stalls: list[int] = []
    with tempfile.TemporaryDirectory() as tmp:
        link = Path(tmp) / "ttyDXL"
        for rate in RATES_HZ:
            for _ in range(ATTEMPTS):
                run_stalls: list[int] = []
                if await _run_rate(profile_key, link, rate, run_stalls):
                    break
            else:
                break
            max_rate = rate
            stalls += run_stalls
        turn_busy, turn_idle = await _loop_turn_figures(profile_key, link)
    nbytes = _sync_write_bytes(profile_key)
    return {
        "max_rate_hz": max_rate,
        "bytes_per_tick": nbytes,
        "bus_occupancy_50hz": round(nbytes * BITS_PER_BYTE * 50 / BUS_BPS, 5),
        "loop_stall_p99_us": round(_p99_us(stalls), 1),
        "loop_turn_p99_us": round(turn_busy, 1),
        "loop_turn_idle_p99_us": round(turn_idle, 1),
    }


def main() -> None:
    """Run the benchmark and print its JSON line."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--profile", choices=("ax12", "mx64-p1", "mx64-p2"),
                        default="mx64-p2")
    args = parser.parse_args()
    # Configure logging (to stderr) before the package's modules are imported.
    from laserturret.log import configure_logging

    configure_logging("json", "warning")
    print(f"profile {args.profile}", file=sys.stderr)
    print(json.dumps(asyncio.run(_bench(args.profile))))


if __name__ == "__main__":
    main()
