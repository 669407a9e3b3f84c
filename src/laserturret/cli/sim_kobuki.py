"""``laserturret sim kobuki``: a simulated Kobuki on a pty until interrupted.

Any Kobuki driver (ours, the official C++ one, a ROS node) can open the printed path
(or the ``--link`` symlink) as it would open ``/dev/kobuki``.
"""

from __future__ import annotations

import argparse
import asyncio
import signal
import sys

from laserturret.cli import EXIT_OK, EXIT_USAGE
from laserturret.config import load_settings
from laserturret.errors import DeviceError
from laserturret.sim.kobuki import KobukiSim, Pacing


def register_sim(sims: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``sim kobuki``."""
    p = sims.add_parser("kobuki", help="simulated Kobuki base on a pseudo-terminal")
    p.add_argument("--link", metavar="PATH",
                   help="also expose the pty as this symlink (e.g. /tmp/kobuki)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    settings = load_settings(args.config)
    try:
        return asyncio.run(_serve(KobukiSim(settings.mobile_base.sim, link=args.link,
                                            pacing=Pacing.REALTIME)))
    except DeviceError as err:
        print(f"laserturret: {err}", file=sys.stderr)
        return EXIT_USAGE


async def _serve(sim: KobukiSim) -> int:
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    try:
        await sim.start()
        print(sim.path, flush=True)
        await stop.wait()
    finally:
        await sim.close()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
    return EXIT_OK
