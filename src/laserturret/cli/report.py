"""``laserturret report FILES... --out DIR [--json] [--allow-truncated]``.

FILES are recordings holding experiment trials (``/experiment/*/trial`` topics) or the
published feedback data file (``icra2019_feedback_experiment.npz``, recognised by its
arrays). Writes the thesis' figures 4.2-4.4 and the relloc figures as PNG and
``report.html`` (self-contained) into DIR, and prints the headline numbers: as one JSON
object with ``--json``, as lines of text otherwise. A file that is not a recording or
not the data layout, or that is broken, exits 2 naming it.
"""

from __future__ import annotations

import argparse
import json
import sys

from laserturret.cli import EXIT_OK, EXIT_USAGE
from laserturret.errors import RecordingError


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``report`` command."""
    cmd = sub.add_parser("report", help="figures and tables of the experiments (thesis ch. 4)")
    cmd.add_argument("files", nargs="+", metavar="FILE",
                     help="recordings (.mcap) or the published feedback data (.npz)")
    cmd.add_argument("--out", required=True, metavar="DIR", help="directory for PNG and HTML")
    cmd.add_argument("--json", action="store_true", help="print the headline numbers as JSON")
    cmd.add_argument("--allow-truncated", action="store_true",
                     help="read what a truncated recording (crash, full disk) holds")
    cmd.set_defaults(func=_report)


def _report(args: argparse.Namespace) -> int:
    # Here, not at the top: matplotlib and the MCAP stack would add 0.7 s to the start
    # of every laserturret command.
    from laserturret.report.build import build_report  # noqa: PLC0415
    from laserturret.report.trials import load_inputs  # noqa: PLC0415

    try:
        trials = load_inputs(args.files, allow_truncated=args.allow_truncated)
    except RecordingError as err:
        print(f"laserturret report: {err}", file=sys.stderr)
        return EXIT_USAGE
    if not (trials.pointing or trials.relloc):
        print("laserturret report: no experiment trials in "
              f"{', '.join(args.files)} (topics /experiment/pointing_feedback/trial, "
              "/experiment/relloc/trial)", file=sys.stderr)
        return EXIT_USAGE
    try:
        report = build_report(trials, args.out)
    except OSError as err:
        print(f"laserturret report: cannot write to {args.out}: {err.strerror or err}",
              file=sys.stderr)
        return EXIT_USAGE
    if args.json:
        print(json.dumps(report.summary, allow_nan=False))
        return EXIT_OK
    for key, value in report.summary.items():
        if key != "inputs":
            print(f"{key}: {value}")
    print(f"wrote {', '.join(str(p) for p in report.files)}")
    return EXIT_OK
