"""``laserturret sim ...``: run a simulated device on its own, on a pseudo-terminal."""

from __future__ import annotations

import argparse

from laserturret.cli import sim_kobuki


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``sim`` command group; each simulator module adds its subcommand."""
    group = sub.add_parser("sim", help="run a simulated device for other programs to use")
    sims = group.add_subparsers(dest="sim_command", metavar="DEVICE", required=True)
    sim_kobuki.register_sim(sims)
