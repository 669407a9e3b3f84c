"""The reconnect helper: backoff by the policy, retried errors only, quieter logs."""

from __future__ import annotations

import asyncio
import threading

import pytest
from structlog.testing import capture_logs

from laserturret.config import ImuConfig, MobileBaseConfig, ServosConfig
from laserturret.devices.reconnect import (
    LOG_EVERY,
    BackoffPolicy,
    Reconnector,
    ReconnectState,
)
from laserturret.errors import DeviceInitError, DeviceNotFoundError


def test_policy_doubles_up_to_the_cap() -> None:
    p = BackoffPolicy(0.1, 2.0, 2.0)
    assert [p.delay_s(n) for n in range(7)] == [0.1, 0.2, 0.4, 0.8, 1.6, 2.0, 2.0]
    assert p.delay_s(10_000) == 2.0  # no overflow however long it fails


def test_every_device_section_has_the_constants() -> None:
    for cfg in (ServosConfig(), MobileBaseConfig(), ImuConfig()):
        p = BackoffPolicy.from_config(cfg)
        assert 0.0 <= p.initial_s <= p.max_s and p.factor >= 1.0
    with pytest.raises(ValueError, match="reconnect_initial_s"):
        ServosConfig(reconnect_initial_s=5.0, reconnect_max_s=1.0)


async def test_run_retries_the_listed_errors_and_returns_the_result() -> None:
    waits: list[float] = []

    async def sleep(s: float) -> None:
        waits.append(s)

    attempts = 0

    async def connect() -> str:
        nonlocal attempts
        attempts += 1
        if attempts < 4:
            raise DeviceNotFoundError("not yet")
        return "link"

    r = Reconnector("probe", BackoffPolicy(0.1, 0.3), (DeviceNotFoundError,))
    with capture_logs() as logs:
        assert await r.run(connect, sleep=sleep) == "link"
    assert waits == [0.1, 0.2, 0.3, 0.3]
    assert (r.state, r.failures, r.reconnects) == (ReconnectState.CONNECTED, 3, 1)
    # The first failure is a warning; repeats are quiet until every LOG_EVERY-th.
    assert [e["event"] for e in logs if e["log_level"] == "warning"] == [
        "reconnect attempt failed"]


async def test_run_lets_other_errors_through_and_stops_when_cancelled() -> None:
    async def refused() -> None:
        raise DeviceInitError("wrong firmware")

    r = Reconnector("probe", BackoffPolicy(0.0, 0.0), (DeviceNotFoundError,))
    with pytest.raises(DeviceInitError):
        await r.run(refused)

    async def never() -> None:
        raise DeviceNotFoundError("gone")

    slow = Reconnector("probe", BackoffPolicy(30.0, 30.0), (DeviceNotFoundError,))
    task = asyncio.ensure_future(slow.run(never))
    await asyncio.sleep(0)
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task
    assert slow.state is ReconnectState.STOPPED


def test_run_blocking_stops_at_once_when_asked() -> None:
    stop = threading.Event()
    calls = 0

    def connect() -> bool:
        nonlocal calls
        calls += 1
        if calls == LOG_EVERY + 1:
            stop.set()
        raise DeviceNotFoundError("gone")

    r = Reconnector("probe", BackoffPolicy(0.0, 0.0), (DeviceNotFoundError,))
    assert r.run_blocking(connect, stop) is None
    assert r.state is ReconnectState.STOPPED and r.failures == LOG_EVERY + 1
