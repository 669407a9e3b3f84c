"""The ticker: absolute deadlines, overruns skipped and counted, no bursts."""

from __future__ import annotations

import math

import pytest

from laserturret.runtime import tick as tick_module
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


async def test_default_clock_is_perf_counter(monkeypatch: pytest.MonkeyPatch) -> None:
    # The lateness figure must come from perf_counter, not the loop clock (1 ms under
    # uvloop): patch it and see the ticker follow it.
    t = FakeTime()
    monkeypatch.setattr(tick_module.time, "perf_counter", t.clock)
    ticker = Ticker(50.0, sleep=t.sleep)
    ticks = [k async for k in ticker.run(3)]
    assert ticks[0].deadline_s == pytest.approx(100.0)
    assert ticks[2].deadline_s == pytest.approx(100.04)


def test_rate_must_be_positive() -> None:
    with pytest.raises(ValueError, match="rate_hz"):
        Ticker(0.0)


class CoarseTime(FakeTime):
    """Timers that wake on the next whole millisecond, as epoll's do."""

    async def sleep(self, dt: float) -> None:
        if dt <= 0.0:
            self.now += 0.00001  # one loop turn
        else:
            self.now = math.ceil((self.now + dt) * 1000.0) / 1000.0 + 0.00002


async def test_spinning_the_last_millisecond_beats_the_timer_granularity() -> None:
    t, u = CoarseTime(), CoarseTime()
    t.now = u.now = 100.0003
    plain = Ticker(50.0, clock=t.clock, sleep=t.sleep)
    spun = Ticker(50.0, clock=u.clock, sleep=u.sleep, spin_s=0.001)
    async for _ in plain.run(50):
        t.work(0.0031)
    async for _ in spun.run(50):
        u.work(0.0031)
    assert plain.stats().lateness_p50_ms > 0.5   # up to a whole millisecond late
    assert spun.stats().lateness_max_ms < 0.05
    with pytest.raises(ValueError, match="spin_s"):
        Ticker(50.0, spin_s=0.02)
