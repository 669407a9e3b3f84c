"""Simulator tests: log to this test's stream."""

from __future__ import annotations

import sys

import pytest

from laserturret.log import configure_logging


@pytest.fixture(autouse=True)
def _log_to_this_test() -> None:
    # CLI tests leave structlog writing to their own (by now closed) capture stream.
    configure_logging("console", "info", stream=sys.stderr)
