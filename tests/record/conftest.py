"""Fixtures for the record tests."""

from __future__ import annotations

import foxglove
import pytest


@pytest.fixture(scope="session", autouse=True)
def foxglove_runtime() -> None:
    """The foxglove-sdk starts one process-wide async runtime (an epoll, an eventfd, a
    socket pair) with its first server and keeps it for the life of the process: make it
    before any per-test leak snapshot is taken."""
    foxglove.start_server(host="127.0.0.1", port=0, context=foxglove.Context()).stop()
