"""Benchmark the IMU path through the board emulator; prints one JSON line.

- ``samples_per_s``: samples delivered to a loop subscriber per second of wall time,
  with the emulator in real time (fusion at 100 Hz, decimated to 50 Hz).
- ``decode_us``: mean cost of decoding one quaternion notification (codec only).
- ``latency_p50_ms`` / ``latency_p99_ms``: from the notification's arrival at the
  client (its ``stamp_ns``) to the pointing ray computed from it by a coroutine
  awaiting ``samples()`` (the configured pointing model), i.e. the ray ready for the
  loop. The radio is not modelled: on hardware add about one BLE connection interval
  plus the BlueZ D-Bus hop.
- ``capacity_samples_per_s``: notifications the client absorbs per second when the
  emulator sends them as one burst (headroom above the 100 Hz stream).

Usage: ``PYTHONPATH=src python scripts/bench_imu.py [--duration-s 5]``
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import time

from laserturret.config import Settings
from laserturret.config.imu import ImuConfig
from laserturret.devices.metawear import codec
from laserturret.devices.metawear.client import MetaWearImu
from laserturret.log import configure_logging
from laserturret.runtime.compose import build_pointing
from laserturret.sim.metawear_board import MetaMotionR, ScriptedMotion

DECODE_ROUNDS = 100_000
BURST_S = 20.0
"""Board seconds sent in one burst for the capacity figure (2000 notifications)."""


def bench_decode() -> float:
    data = codec.encode_quaternion(0.1, -0.2, 0.3, 0.9273618495495703)
    t0 = time.perf_counter_ns()
    for _ in range(DECODE_ROUNDS):
        codec.decode_notification(data)
    return (time.perf_counter_ns() - t0) / DECODE_ROUNDS / 1000.0


async def bench_realtime(duration_s: float) -> tuple[float, list[float]]:
    board = MetaMotionR(ScriptedMotion.yaw_sweep(0.8, 4.0, 100), realtime=True)
    imu = MetaWearImu(ImuConfig(), board.transport_factory)
    await imu.start()
    latencies_ms: list[float] = []

    settings = Settings()
    model = build_pointing(settings.body, settings.pointing)

    async def consume() -> None:
        async for s in imu.samples():
            model.ray(s.q_world_sensor)
            latencies_ms.append((time.monotonic_ns() - s.stamp_ns) / 1e6)

    task = asyncio.create_task(consume())
    t0 = time.monotonic()
    await asyncio.sleep(duration_s)
    elapsed = time.monotonic() - t0
    await imu.close()
    await task
    return len(latencies_ms) / elapsed, latencies_ms


async def bench_capacity() -> float:
    board = MetaMotionR(ScriptedMotion.yaw_sweep(0.8, 4.0, 10))
    imu = MetaWearImu(ImuConfig(sample_rate_hz=100.0), board.transport_factory)
    await imu.start()
    before = imu.stats.samples
    t0 = time.perf_counter_ns()
    board.advance(BURST_S)
    dt_s = (time.perf_counter_ns() - t0) / 1e9
    n = imu.stats.samples - before
    await imu.close()
    return n / dt_s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration-s", type=float, default=5.0)
    args = parser.parse_args()
    configure_logging("json", "warning")
    decode_us = bench_decode()
    rate, lat = asyncio.run(bench_realtime(args.duration_s))
    capacity = asyncio.run(bench_capacity())
    q = statistics.quantiles(lat, n=100)
    print(json.dumps({
        "samples_per_s": round(rate, 2),
        "decode_us": round(decode_us, 3),
        "latency_p50_ms": round(q[49], 4),
        "latency_p99_ms": round(q[98], 4),
        "capacity_samples_per_s": round(capacity),
        "duration_s": args.duration_s,
    }))


if __name__ == "__main__":
    main()
