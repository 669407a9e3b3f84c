"""The simulated laser diode: on or off, with its switching history (the truth)."""

from __future__ import annotations

import time
from collections.abc import Callable


class SimLaserDiode:
    """A diode whose power the daemon switches; the scene reads it to draw the dot."""

    def __init__(self, clock_ns: Callable[[], int] = time.monotonic_ns) -> None:
        self._clock_ns = clock_ns
        self.on = False
        #: ``(stamp_ns, on)`` of every change, in order.
        self.changes: list[tuple[int, bool]] = []

    def switch(self, on: bool) -> None:
        """Power the diode (or not)."""
        if on != self.on:
            self.on = on
            self.changes.append((self._clock_ns(), on))
