"""``laserturret replay FILE.mcap [--json] [--speed X]``: a recorded run through the
current code.

The recorded demo runs again (its config, demo and seed from the recording's metadata)
with every device role on its ``replay`` backend, and its decisions (state transitions,
relloc results, goals) are compared with the recorded ones. Exit codes: 0 they match; 3
they differ; 2 the file is not a recording this version replays (not MCAP, truncated,
another format version, metadata missing) or a bad flag; the message names the problem.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from laserturret.cli import EXIT_NO_ANSWER, EXIT_OK, EXIT_USAGE
from laserturret.errors import RecordingError


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``replay``."""
    p = sub.add_parser("replay", help="re-run a recorded run and compare its decisions")
    p.add_argument("file", metavar="FILE.mcap", help="a recording (laserturret run --record)")
    p.add_argument("--json", action="store_true", help="print the comparison as one JSON object")
    p.add_argument("--speed", type=float, default=1.0,
                   help="playback speed; only 1 (the robot's tick and controllers run in real "
                        "time, so a faster playback would change the decisions)")
    p.set_defaults(func=_replay)


def _replay(args: argparse.Namespace) -> int:
    if not math.isfinite(args.speed) or args.speed != 1.0:
        print(f"laserturret replay: --speed {args.speed}: only 1 is supported (the robot "
              "ticks at its configured rate in real time; another speed would change what "
              "it decides)", file=sys.stderr)
        return EXIT_USAGE
    # Here, not at the top: the MCAP stack and the daemon load slowly.
    from laserturret.record.reader import open_recording  # noqa: PLC0415
    from laserturret.runtime.loop import run as run_on_loop  # noqa: PLC0415
    from laserturret.runtime.replay.session import load_replay, replay  # noqa: PLC0415

    try:
        with open_recording(args.file) as recording:
            source = load_replay(recording)
    except RecordingError as err:
        print(f"laserturret replay: {err}", file=sys.stderr)
        return EXIT_USAGE
    report = run_on_loop(replay(source), source.settings.loop.event_loop)
    out = report.as_dict()
    if args.json:
        print(json.dumps(out, allow_nan=False))
    else:
        print(f"replay of {out['file']} ({out['demo']}): "
              f"{'decisions match' if out['matched'] else 'decisions differ'}")
        for kind, ok in out["match"].items():
            print(f"  {kind:8s} {'match' if ok else 'differ'}")
        for line in out["differences"]:
            print(f"  - {line}")
    return EXIT_OK if report.comparison.matched else EXIT_NO_ANSWER
