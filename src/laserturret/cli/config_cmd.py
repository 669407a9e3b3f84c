"""``laserturret config check``: validate a configuration and print it resolved."""

from __future__ import annotations

import argparse
import json

from laserturret.cli import EXIT_OK
from laserturret.config import load_settings


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``config`` command group."""
    group = sub.add_parser("config", help="validate and show the configuration")
    cmds = group.add_subparsers(dest="config_command", metavar="COMMAND", required=True)
    check = cmds.add_parser(
        "check", help="validate a config file (plus environment) and print the result"
    )
    check.add_argument("file", nargs="?", help="TOML file (default: --config or the defaults)")
    check.set_defaults(func=_check)


def _check(args: argparse.Namespace) -> int:
    settings = load_settings(args.file or args.config)
    print(json.dumps(settings.model_dump(mode="json"), indent=2))
    return EXIT_OK
