"""Fixtures: logging to this test's own stderr.

Other tests (the CLI's) configure logging onto a captured stream that pytest closes after
them; the servo code looks its logger up at each use, so re-point it for every test.
"""

from __future__ import annotations

import sys

import pytest

from laserturret.log import configure_logging


@pytest.fixture(autouse=True)
def _log_to_stderr() -> None:
    configure_logging("console", "info", stream=sys.stderr)
