"""The event-loop runner: uvloop or the standard loop, by name."""

from __future__ import annotations

import asyncio

import pytest

from laserturret.runtime.loop import run
from laserturret.runtime.tick import Ticker


async def _tick_kind() -> tuple[str, int]:
    ticker = Ticker(500.0)
    n = len([t async for t in ticker.run(5)])
    return type(asyncio.get_running_loop()).__module__.split(".")[0], n


@pytest.mark.parametrize(("name", "module"), [("uvloop", "uvloop"), ("asyncio", "asyncio")])
def test_runs_on_the_named_loop(name: str, module: str) -> None:
    kind, ticks = run(_tick_kind(), name)  # type: ignore[arg-type]
    assert kind == module
    assert ticks == 5
