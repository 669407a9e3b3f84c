"""Fixtures: logging to this test's own stderr; no leaked threads or fds.

Other tests (the CLI's) configure logging onto a captured stream that pytest closes after
them; the servo code looks its logger up at each use, so re-point it for every test.
"""

from __future__ import annotations

import os
import sys
import threading
from collections.abc import Iterator

import pytest

from laserturret.log import configure_logging


@pytest.fixture(autouse=True)
def _log_to_stderr() -> None:
    configure_logging("console", "info", stream=sys.stderr)


def _open_fds() -> set[str]:
    return set(os.listdir("/proc/self/fd"))


@pytest.fixture(autouse=True)
def _no_leaks() -> Iterator[None]:
    """Fail a test that leaves a servo thread or a file descriptor (pty, port) open."""
    threads, fds = set(threading.enumerate()), _open_fds()
    yield
    left = [t for t in set(threading.enumerate()) - threads if t.is_alive()
            and t.name in ("servo-bus", "sim-servo-bus")]
    assert not left, left
    leaked = {f for f in _open_fds() - fds if os.path.exists(f"/proc/self/fd/{f}")}
    assert not leaked, [os.readlink(f"/proc/self/fd/{f}") for f in leaked]
