"""The fixed-rate tick: absolute deadlines, skipped (not burst) overruns, lateness stats.

Deadlines and lateness are on ``time.perf_counter`` (or an injected clock), not on the
event loop's clock: uvloop's ``loop.time()`` has millisecond resolution, which would
hide exactly the sub-millisecond lateness the figure is for. The wait itself is the
loop's ``asyncio.sleep``; its rounding shows up, honestly, as lateness.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import AsyncIterator, Awaitable, Callable
from dataclasses import dataclass

import numpy as np

#: Lateness samples kept for the statistics: 5 min at 50 Hz (120 kB).
STATS_WINDOW = 15_000


@dataclass(frozen=True, slots=True)
class Tick:
    """One tick: its index (missed ticks are skipped, so indices can jump), its
    deadline on the loop clock (s) and how late the loop woke for it (s)."""

    index: int
    deadline_s: float
    lateness_s: float


@dataclass(frozen=True, slots=True)
class TickStats:
    """Tick health since start: ticks run, ticks skipped, lateness percentiles (ms)."""

    ticks: int
    overruns: int
    lateness_p50_ms: float
    lateness_p99_ms: float
    lateness_max_ms: float


class Ticker:
    """Yields :class:`Tick` at ``rate_hz`` on absolute deadlines.

    ``deadline += period`` each tick, so the work time and wake-up latency never
    accumulate into drift. When the loop falls behind by a whole period or more, the
    missed ticks are skipped and counted as overruns: bursting to catch up would
    spam the servos with stale targets.

    Both event loops wake timers at millisecond granularity (epoll's timeout), so a plain
    sleep lands up to 1 ms late. With ``spin_s`` the ticker sleeps until that long before
    the deadline and then yields to the loop (``sleep(0)``: other callbacks still run)
    until the deadline: sub-millisecond lateness for about ``spin_s / 2`` of CPU a tick.
    """

    def __init__(
        self,
        rate_hz: float,
        clock: Callable[[], float] | None = None,
        sleep: Callable[[float], Awaitable[None]] = asyncio.sleep,
        spin_s: float = 0.0,
    ) -> None:
        """``clock`` (seconds; ``time.perf_counter`` by default) and ``sleep`` are
        injectable so that tests drive time instead of waiting for it."""
        if not rate_hz > 0.0:
            raise ValueError("rate_hz must be positive")
        if not 0.0 <= spin_s < 1.0 / rate_hz:
            raise ValueError("spin_s must lie in [0, period)")
        self.spin_s = spin_s
        self.period_s = 1.0 / rate_hz
        self._clock = clock if clock is not None else time.perf_counter
        self._sleep = sleep
        self.overruns = 0
        self.ticks = 0
        self._lateness_ns = np.zeros(STATS_WINDOW, dtype=np.int64)

    async def run(self, count: int | None = None) -> AsyncIterator[Tick]:
        """Tick ``count`` times (forever when ``None``); the first tick is immediate."""
        clock = self._clock
        deadline = clock()
        index = 0
        while count is None or self.ticks < count:
            now = clock()
            if now < deadline - self.spin_s:
                await self._sleep(deadline - self.spin_s - now)
                now = clock()
            while now < deadline:
                await self._sleep(0.0)
                now = clock()
            behind = int((now - deadline) / self.period_s)
            if behind > 0:
                self.overruns += behind
                index += behind
                deadline += behind * self.period_s
            lateness = max(0.0, now - deadline)
            self._lateness_ns[self.ticks % STATS_WINDOW] = int(lateness * 1e9)
            self.ticks += 1
            yield Tick(index, deadline, lateness)
            index += 1
            deadline += self.period_s

    def lateness_ns(self) -> np.ndarray:
        """Every lateness kept (the last :data:`STATS_WINDOW` ticks), in tick order, ns."""
        n = min(self.ticks, STATS_WINDOW)
        if self.ticks <= STATS_WINDOW:
            return self._lateness_ns[:n].copy()
        k = self.ticks % STATS_WINDOW
        return np.concatenate([self._lateness_ns[k:], self._lateness_ns[:k]])

    def stats(self) -> TickStats:
        """Lateness over the last :data:`STATS_WINDOW` ticks, and the counters."""
        n = min(self.ticks, STATS_WINDOW)
        late = self._lateness_ns[:n] / 1e6 if n else np.zeros(1)
        return TickStats(
            ticks=self.ticks,
            overruns=self.overruns,
            lateness_p50_ms=float(np.percentile(late, 50)),
            lateness_p99_ms=float(np.percentile(late, 99)),
            lateness_max_ms=float(late.max()),
        )


def monotonic_ns() -> int:
    """The stamp clock of the 50 Hz path (``time.monotonic_ns``)."""
    return time.monotonic_ns()
