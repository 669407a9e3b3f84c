"""Explicit state machines for the demos: an enum of states, the allowed transitions,
every transition logged and kept (the thesis' ``state`` topic that marks trials)."""

from __future__ import annotations

import time
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Generic, TypeVar

from laserturret.log import get_logger

S = TypeVar("S", bound=Enum)
_LOG = get_logger("runtime.demo")


@dataclass(frozen=True, slots=True)
class Transition:
    """One state change: ``stamp_ns`` on the stamp clock, with what the demo noted."""

    demo: str
    old: str
    new: str
    stamp_ns: int
    info: dict[str, Any] = field(default_factory=dict)


class StateMachine(Generic[S]):
    """The states of one demo run.

    Raises (from :meth:`go`):
        RuntimeError: a transition that the table does not allow (a programming error).
    """

    def __init__(
        self,
        demo: str,
        initial: S,
        transitions: Mapping[S, Collection[S]],
        *,
        clock_ns: Callable[[], int] = time.monotonic_ns,
        listeners: Collection[Callable[[Transition], None]] = (),
    ) -> None:
        self.demo = demo
        self.state = initial
        self._table = transitions
        self._clock_ns = clock_ns
        self._listeners = list(listeners)
        self.history: list[Transition] = [
            Transition(demo, "", initial.value, clock_ns(), {})]
        _LOG.info("state", demo=demo, old="", new=initial.value)

    def add_listener(self, listener: Callable[[Transition], None]) -> None:
        """Also tell ``listener`` about every transition from now on."""
        self._listeners.append(listener)

    def go(self, new: S, **info: Any) -> None:
        """Move to ``new`` (logged and kept with ``info``)."""
        if new not in self._table.get(self.state, ()):
            raise RuntimeError(f"{self.demo}: no transition {self.state.value} -> {new.value}")
        t = Transition(self.demo, self.state.value, new.value, self._clock_ns(), dict(info))
        self.state = new
        self.history.append(t)
        _LOG.info("state", demo=self.demo, old=t.old, new=t.new, **info)
        for listener in self._listeners:
            listener(t)

    def phases_s(self) -> dict[str, float]:
        """Seconds spent in each state (summed over visits; the current one up to now)."""
        out: dict[str, float] = {}
        stamps = [t.stamp_ns for t in self.history[1:]] + [self._clock_ns()]
        for t, end in zip(self.history, stamps, strict=True):
            out[t.new] = out.get(t.new, 0.0) + (end - t.stamp_ns) / 1e9
        return {k: round(v, 3) for k, v in out.items()}
