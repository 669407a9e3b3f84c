"""Recording benchmark: what recording costs the 50 Hz tick, file size, writer throughput.

Run: ``.venv/bin/python scripts/bench_record.py [--seconds S]``. Prints one JSON line:

* ``record_stall_p99_us``: p99 over ticks of the time one tick spends recording (building
  its messages with :mod:`laserturret.record.channels` and the ``log`` calls), with the
  :class:`~laserturret.record.McapRecorder` writer thread running beside it; also
  ``record_stall_p50_us``, ``record_log_p99_us`` (the ``log`` calls alone) and
  ``tick_work_p99_us_without`` / ``_with`` (a fixed synthetic tick workload timed
  without and with recording: how much the writer thread slows the rest of the tick
  through the GIL);
* ``mb_per_min``: file size per minute of the synthetic go-to-goal run (``run_*``);
* ``messages_per_s``: writer throughput, messages written per second of wall time when
  fed as fast as the queue takes them (the recording's ceiling, not the run's rate);
* ``run_messages_per_s`` and ``dropped`` of the paced run (dropped should be 0).

The go-to-goal streams are synthetic, at their real rates: IMU, ray + dot (pointing,
scene dot and ray, laser target), joint command, Kobuki feedback and odometry, velocity
command and transforms at 50 Hz; servo read-backs 2 Hz per joint; robot, user and planned
path 1 Hz; a state change every 10 s. The run is paced in real time on absolute 20 ms
deadlines, like the daemon's ticker.

``--daemon`` measures the real thing instead: a whole simulated ``laserturret run
go-to-goal`` with ``--record``: ``record_stall_p99_us`` is then the p99 over ticks of
the time the recorder's per-tick observer held the tick (against 0 without recording),
``mb_per_min`` the file's size per minute of the run and ``messages_per_s`` the messages
written per second of it, with the tick's own lateness with and without recording.
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from laserturret.record import McapRecorder, RecordSink
from laserturret.record import channels as ch

RATE_HZ = 50
TICK_NS = 1_000_000_000 // RATE_HZ


def _tick_work(rng: np.random.Generator) -> float:
    """A stand-in for the tick's own work (a few small numpy operations)."""
    m = rng.standard_normal((3, 3))
    v = rng.standard_normal((64, 3))
    return float(np.linalg.norm(v @ m, axis=1).sum())


def _emit(sink: RecordSink, k: int, stamp_ns: int, rng: np.random.Generator,
          log_ns: list[int]) -> None:
    """Build and log tick ``k``'s messages; adds the time spent in ``log`` to ``log_ns``."""
    t = k / RATE_HZ
    wobble = 0.02 * rng.standard_normal(3)
    dot_base = np.array([2.0 + math.sin(0.2 * t), math.cos(0.3 * t), 0.0]) + wobble * [1, 1, 0]
    robot = (0.3 * t % 4.0, 0.1 * math.sin(t), 0.05 * t)
    q = rng.standard_normal(4)
    q /= np.linalg.norm(q)
    msgs: list[tuple[str, object]] = [
        (ch.IMU, ch.imu(q)),
        (ch.POINTING, ch.pointing((0, 0, 1.6), (0.7, 0.1, -0.7), dot_base, dot_base, None)),
        (ch.DOT, ch.dot(stamp_ns, dot_base)),
        (ch.RAY, ch.ray(stamp_ns, (0, 0, 1.6), (0.7, 0.1, -0.7), dot_base)),
        (ch.LASER_TARGET, ch.laser_target(dot_base, True)),
        (ch.JOINT_COMMAND, ch.joint_command(0.3 + wobble[0], -0.4 + wobble[1], False)),
        (ch.BASE_FEEDBACK, ch.base_feedback(0, 0, 0, 0, 15.1 + 0.01 * wobble[2], 0, 0, False)),
        (ch.BASE_ODOMETRY, ch.base_odometry(*robot, 0.3, 0.05)),
        (ch.BASE_VELOCITY_COMMAND, ch.base_velocity_command(0.3, 0.05 + wobble[2])),
        (ch.TRANSFORMS, ch.transforms(stamp_ns, [
            ch.Link.planar(ch.FRAME_HUMAN, ch.FRAME_BASE, 2.0, -2.0, 1.57),
            ch.Link.planar(ch.FRAME_BASE, ch.FRAME_ODOM, 0.0, 0.0, 0.0),
            ch.Link.planar(ch.FRAME_ODOM, ch.FRAME_ROBOT, *robot),
        ])),
    ]
    if k % (RATE_HZ // 2) == 0:  # servo read-backs, 2 Hz per joint
        msgs += [(ch.SERVO_READBACK, ch.servo_readback(j, 0.3, 40.0, 12.0, 0.1))
                 for j in ("pan", "tilt")]
    if k % RATE_HZ == 0:  # 1 Hz scene furniture
        path = np.column_stack([np.linspace(0, 3, 20), 0.2 * np.sin(np.linspace(0, 3, 20))])
        msgs += [(ch.ROBOT, ch.robot(stamp_ns)), (ch.USER, ch.user(stamp_ns, 1.75)),
                 (ch.PLANNED_PATH, ch.planned_path(stamp_ns, path))]
    if k % (10 * RATE_HZ) == 0:
        msgs.append((ch.STATE, ch.state("go_to_goal", "idle", "moving")))
    t0 = time.perf_counter_ns()
    for topic, msg in msgs:
        sink.log(topic, msg, stamp_ns)
    log_ns.append(time.perf_counter_ns() - t0)


def _paced(seconds: float, sink: RecordSink | None) -> dict[str, list[int]]:
    """Run the synthetic ticks in real time; per tick: tick work, recording, log calls."""
    rng = np.random.default_rng(1)
    work_ns: list[int] = []
    record_ns: list[int] = []
    log_ns: list[int] = []
    start = time.monotonic_ns()
    for k in range(int(seconds * RATE_HZ)):
        deadline = start + k * TICK_NS
        delay = deadline - time.monotonic_ns()
        if delay > 0:
            time.sleep(delay / 1e9)
        t0 = time.perf_counter_ns()
        _tick_work(rng)
        t1 = time.perf_counter_ns()
        work_ns.append(t1 - t0)
        if sink is not None:
            _emit(sink, k, deadline, rng, log_ns)
            record_ns.append(time.perf_counter_ns() - t1)
    return {"work": work_ns, "record": record_ns, "log": log_ns}


def _p99_us(values: list[int]) -> float:
    return round(float(np.percentile(values, 99)) / 1000.0, 1)


def _throughput(directory: Path) -> float:
    """Messages per second the writer gets through when fed without pause."""
    rng = np.random.default_rng(2)
    n_ticks = 2000
    rec = McapRecorder(directory / "throughput.mcap", {}, queue_messages=40_000)
    log_ns: list[int] = []
    t0 = time.perf_counter()
    for k in range(n_ticks):
        _emit(rec, k, k * TICK_NS, rng, log_ns)
    rec.close()
    elapsed = time.perf_counter() - t0
    return rec.stats().written / elapsed


def _daemon_run(path: Path | None) -> dict[str, float]:
    import asyncio

    from laserturret.config import Settings
    from laserturret.log import configure_logging
    from laserturret.runtime.daemon import Daemon, RunOptions
    from laserturret.runtime.loop import run

    configure_logging("json", "error")
    daemon = Daemon(Settings(), RunOptions("go-to-goal", seed=3,
                                           record=None if path is None else str(path)))
    t0 = time.perf_counter()
    report = run(daemon.run(asyncio.Event()))
    seconds = time.perf_counter() - t0
    lateness = daemon.robot.ticker.lateness_ns()
    out = {"seconds": seconds, "success": float(report.success),
           "tick_lateness_p99_us": float(np.percentile(lateness, 99)) / 1e3}
    if daemon.recorder is not None and daemon.sink is not None:
        cost = list(daemon.recorder.tick_cost_ns)
        out.update(stall_p99_us=_p99_us(cost), written=float(daemon.sink.stats().written),
                   dropped=float(daemon.sink.stats().dropped))
    return out


def _daemon_main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "go_to_goal.mcap"
        without = _daemon_run(None)
        with_rec = _daemon_run(path)
        size_mb = path.stat().st_size / 1e6
    print(json.dumps({
        "messages_per_s": round(with_rec["written"] / with_rec["seconds"]),
        "record_stall_p99_us": with_rec["stall_p99_us"],
        "mb_per_min": round(size_mb / with_rec["seconds"] * 60.0, 3),
        "tick_lateness_p99_us_without": round(without["tick_lateness_p99_us"], 1),
        "tick_lateness_p99_us_with": round(with_rec["tick_lateness_p99_us"], 1),
        "dropped": with_rec["dropped"],
        "runs_succeeded": without["success"] + with_rec["success"],
        "seconds": round(with_rec["seconds"], 1),
    }))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0] if __doc__ else None)
    parser.add_argument("--seconds", type=float, default=30.0, help="paced run length (s)")
    parser.add_argument("--daemon", action="store_true",
                        help="measure a real simulated go-to-goal instead of synthetic streams")
    args = parser.parse_args(argv)
    if args.daemon:
        _daemon_main()
        return
    with tempfile.TemporaryDirectory() as tmp:
        directory = Path(tmp)
        without = _paced(args.seconds, None)
        path = directory / "go_to_goal.mcap"
        rec = McapRecorder(path, {"config": "{}"})
        with_rec = _paced(args.seconds, rec)
        rec.close()
        stats = rec.stats()
        size_mb = path.stat().st_size / 1e6
        throughput = _throughput(directory)
    print(json.dumps({
        "messages_per_s": round(throughput),
        "record_stall_p99_us": _p99_us(with_rec["record"]),
        "mb_per_min": round(size_mb / args.seconds * 60.0, 3),
        "record_stall_p50_us": round(float(np.median(with_rec["record"])) / 1000.0, 1),
        "record_log_p99_us": _p99_us(with_rec["log"]),
        "tick_work_p99_us_without": _p99_us(without["work"]),
        "tick_work_p99_us_with": _p99_us(with_rec["work"]),
        "run_messages_per_s": round(stats.written / args.seconds),
        "dropped": stats.dropped,
        "status": stats.status.value,
        "seconds": args.seconds,
    }))


if __name__ == "__main__":
    main()
