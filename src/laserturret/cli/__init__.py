"""The ``laserturret`` command line.

Each command group lives in its own module with a ``register(subparsers)``
function; :data:`COMMAND_MODULES` lists them in ``--help`` order.

Exit codes: 0 success; 2 bad usage, bad input or bad configuration; 3 the request
has no valid answer (unreachable target, too few relloc pairs) or a device failed
to start; 1 anything else.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from laserturret import __version__
from laserturret.errors import ConfigError, LaserturretError
from laserturret.log import configure_logging

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2
EXIT_NO_ANSWER = 3

COMMAND_MODULES: tuple[str, ...] = (
    "run", "turret", "point", "relloc", "sim", "config_cmd", "report", "devices", "calibrate",
    "experiment",
)


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser, with every command group registered."""
    parser = argparse.ArgumentParser(
        prog="laserturret",
        description="Pointing-based human-robot interaction with a pan-tilt laser turret.",
    )
    parser.add_argument("--version", action="version", version=f"laserturret {__version__}")
    parser.add_argument("--config", metavar="FILE", help="TOML configuration file")
    parser.add_argument(
        "--log-format", choices=("auto", "console", "json"), default="auto",
        help="log line format (auto: console on a terminal, JSON otherwise)",
    )
    parser.add_argument("--log-level", default="info", help="minimum log level")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(f"laserturret.cli.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    configure_logging(args.log_format, args.log_level)
    try:
        code: int = args.func(args)
    except ConfigError as err:
        print(f"laserturret: {err}", file=sys.stderr)
        return EXIT_USAGE
    except LaserturretError as err:
        print(f"laserturret: {err}", file=sys.stderr)
        return EXIT_FAILURE
    except KeyboardInterrupt:
        return EXIT_FAILURE
    return code
