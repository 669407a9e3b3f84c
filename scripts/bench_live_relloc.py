"""The relloc estimate kept live while the base drives (``[relloc] live_lead_m``).

Runs a driving demo (``go-to-goal`` by default) on the simulated devices (real time,
every driver real) for each seed with the dot leading the robot, and prints one JSON
line: how many runs succeeded, the median and p90 of the relloc position error against
the simulated world's truth when relloc ended and when the drive ended (the estimate the
live pairs left installed), how many of the runs the drive improved, and per seed both
errors and the live pairs and installs. ``--rest`` has the simulated person rest the
arm while the base drives (``[sim] follow_drive = false``): the pairs then teach
nothing, and the estimate must not get worse.

    .venv/bin/python scripts/bench_live_relloc.py [--seeds 1-10] [--lead 1.0]
        [--demo go-to-goal|follow-trajectory] [--rest]

Each run takes 20-40 s of real time; the figures depend on the machine being quiet
(a loaded machine delays the person's simulated reaction and the IMU stream).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
from typing import Any

import numpy as np

from laserturret.config import Settings
from laserturret.log import configure_logging
from laserturret.runtime.daemon import Daemon, RunOptions

#: A run still going after this long (s) is stopped and counted as failed.
RUN_TIMEOUT_S = 240.0


def _seeds(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


async def _run(demo: str, seed: int, lead_m: float, follow: bool) -> dict[str, Any]:
    settings = Settings(relloc={"live_lead_m": lead_m}, sim={"follow_drive": follow})
    daemon = Daemon(settings, RunOptions(demo, seed=seed))
    stop = asyncio.Event()
    task = asyncio.ensure_future(daemon.run(stop))
    try:
        await asyncio.wait_for(asyncio.shield(task), RUN_TIMEOUT_S)
        hung = False
    except TimeoutError:
        stop.set()  # a demo still waiting for the person: a failure, not a hang
        hung = True
    report = await task
    f = report.figures
    return {"seed": seed, "success": report.success and not hung, "hung": hung,
            "relloc_error_m": f.get("relloc_position_error_m"),
            "live_error_m": f.get("relloc_live_position_error_m"),
            "live_pairs": f.get("relloc_live_pairs"),
            "live_installed": f.get("relloc_live_installed")}


def _stat(rows: list[dict[str, Any]], key: str, q: float) -> float | None:
    v = [r[key] for r in rows if r[key] is not None]
    return round(float(np.percentile(v, q)), 4) if v else None


async def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="1-10", help="a seed or a range, e.g. 1-10")
    parser.add_argument("--lead", type=float, default=1.0, help="live_lead_m (m)")
    parser.add_argument("--demo", default="go-to-goal",
                        choices=("go-to-goal", "follow-trajectory"))
    parser.add_argument("--rest", action="store_true",
                        help="the person rests the arm while the base drives")
    args = parser.parse_args()
    configure_logging("json", "error")
    logging.disable(logging.WARNING)
    rows = [await _run(args.demo, seed, args.lead, not args.rest)
            for seed in _seeds(args.seeds)]
    # (A drive that installed nothing reports the relloc's own estimate's error.)
    both = [r for r in rows if None not in (r["relloc_error_m"], r["live_error_m"])]
    print(json.dumps({
        "bench": "live_relloc", "demo": args.demo, "seeds": args.seeds,
        "lead_m": args.lead, "person_follows": not args.rest,
        "succeeded": sum(r["success"] for r in rows), "runs": len(rows),
        "relloc_error_median_m": _stat(rows, "relloc_error_m", 50),
        "relloc_error_p90_m": _stat(rows, "relloc_error_m", 90),
        "after_drive_error_median_m": _stat(rows, "live_error_m", 50),
        "after_drive_error_p90_m": _stat(rows, "live_error_m", 90),
        "improved": sum(r["live_error_m"] < r["relloc_error_m"] for r in both),
        "per_seed": rows,
    }))


if __name__ == "__main__":
    asyncio.run(main())
