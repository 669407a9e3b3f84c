"""Running a coroutine on the configured event loop (uvloop or the standard one).

uvloop is the design card's choice and measured better on the daemon's tick (lower
lateness and CPU, ``scripts/bench_runtime.py``, ``docs/decisions.md``); the standard
loop is ``[loop] event_loop = "asyncio"``. Neither loop's clock is used to measure the
tick (uvloop's ``loop.time()`` has millisecond resolution): the ticker uses
``time.perf_counter``.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Coroutine
from typing import Any, Literal, TypeVar

T = TypeVar("T")

EventLoopName = Literal["uvloop", "asyncio"]


def loop_factory(name: EventLoopName) -> Callable[[], asyncio.AbstractEventLoop]:
    """The constructor of the named event loop."""
    if name == "uvloop":
        import uvloop  # noqa: PLC0415 - only when chosen; the asyncio path needs no C extension

        return uvloop.new_event_loop
    return asyncio.new_event_loop


def run(main: Coroutine[Any, Any, T], name: EventLoopName = "uvloop") -> T:
    """Run ``main`` to completion on a fresh loop of the named kind, then close it."""
    with asyncio.Runner(loop_factory=loop_factory(name)) as runner:
        return runner.run(main)
