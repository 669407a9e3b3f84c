"""The ticker: absolute deadlines, overruns skipped and counted, no bursts."""

from __future__ import annotations

import asyncio
import itertools

import pytest

from laserturret.runtime.tick import Ticker


class FakeTime:
    """A clock that moves only when the ticker sleeps or the test does work."""

    def __init__(self) -> None:
        self.now = 100.0

    def clock(self) -> float:
        return self.now

    async def sleep(self, dt: float) -> None:
        self.now += dt + 0.0002  # the loop always wakes a little late

    def work(self, dt: float) -> None:
        self.now += dt


async def test_deadlines_are_absolute_despite_work_and_late_wakeups() -> None:
    t = FakeTime()
    ticker = Ticker(50.0, clock=t.clock, sleep=t.sleep)
    ticks = []
    async for tick in ticker.run(100):
        ticks.append(tick)
        t.work(0.008)  # 40 % of the period
    assert [k.index for k in ticks] == list(range(100))
    assert ticks[-1].deadline_s == pytest.approx(100.0 + 99 * 0.02)
    assert ticker.overruns == 0
    assert ticker.stats().lateness_max_ms == pytest.approx(0.2, abs=1e-6)


async def test_stall_skips_missed_ticks_without_burst() -> None:
    t = FakeTime()
    ticker = Ticker(100.0, clock=t.clock, sleep=t.sleep)
    ticks = []
    async for tick in ticker.run(6):
        ticks.append(tick)
        if tick.index == 2:
            t.work(0.035)  # a stall of 3.5 periods
    assert [k.index for k in ticks] == [0, 1, 2, 5, 6, 7]
    assert ticker.overruns == 2
    assert 0.0 < ticks[3].lateness_s < 0.01  # resumed within the period, not early
    stats = ticker.stats()
    assert (stats.ticks, stats.overruns) == (6, 2)


async def test_real_loop_clock_by_default() -> None:
    loop = asyncio.get_running_loop()
    before = loop.time()
    ticks = [k async for k in Ticker(1000.0).run(3)]
    after = loop.time()
    indices = [k.index for k in ticks]
    assert len(indices) == 3 and indices == sorted(set(indices))
    # The deadlines are on the loop's clock (another clock has another origin), one
    # period apart per index (skipped ticks skip whole periods).
    assert before <= ticks[0].deadline_s <= ticks[-1].deadline_s <= after
    for a, b in itertools.pairwise(ticks):
        assert b.deadline_s - a.deadline_s == pytest.approx((b.index - a.index) * 0.001)


def test_rate_must_be_positive() -> None:
    with pytest.raises(ValueError, match="rate_hz"):
        Ticker(0.0)
