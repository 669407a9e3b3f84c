"""The experimenter: who says "go" at each step (thesis 4.1.1, 4.2.1).

On the robot the operator reads each step on the terminal, tells the participant, and
presses Enter when the participant is ready; the countdown is shown for them to read
aloud. With simulated participants the operator watches the simulated world instead: a
step goes on as soon as the participant stands where they should.
"""

from __future__ import annotations

import asyncio
import math
import os
from collections.abc import Awaitable, Callable
from typing import Protocol, TextIO

from laserturret.errors import LaserturretError
from laserturret.log import get_logger

_LOG = get_logger("experiments.operator")


class ExperimentAborted(LaserturretError):
    """The operator ended the experiment (end of input)."""


class Operator(Protocol):
    """The person running the experiment."""

    async def confirm(self, step: str) -> None:
        """Wait until the operator says ``step`` may start.

        Raises:
            ExperimentAborted: the operator ended the experiment.
        """

    def show(self, text: str) -> None:
        """Tell the operator ``text`` (a countdown number, a result)."""


class TerminalOperator:
    """The operator at a terminal: prompts on ``output``, Enter on the file descriptor
    ``input_fd``. The descriptor is watched by the event loop (never a blocked thread),
    so the tick never waits for a key and a stop ends the wait at once; lines typed
    ahead are kept for the next steps."""

    def __init__(self, input_fd: int, output: TextIO) -> None:
        self._fd = input_fd
        self._output = output
        self._buffer = b""
        self._eof = False

    async def confirm(self, step: str) -> None:
        """Print ``step`` and wait for Enter."""
        print(f"{step} [Enter]", file=self._output, flush=True)
        while b"\n" not in self._buffer:
            if self._eof:
                raise ExperimentAborted("the operator ended the experiment (end of input)")
            await self._readable()
            chunk = os.read(self._fd, 4096)
            self._eof = not chunk
            self._buffer += chunk
        _, self._buffer = self._buffer.split(b"\n", 1)

    async def _readable(self) -> None:
        loop = asyncio.get_running_loop()
        ready = loop.create_future()
        try:
            loop.add_reader(self._fd, lambda: None if ready.done() else ready.set_result(None))
        except (OSError, ValueError):
            return  # a regular file (input redirected from one): reading never waits
        try:
            await ready
        finally:
            loop.remove_reader(self._fd)

    def show(self, text: str) -> None:
        """Print ``text``."""
        print(text, file=self._output, flush=True)


class SimulatedOperator:
    """The operator of a simulated run: a step starts once ``ready()`` returns (the
    simulated participant stands where they should)."""

    def __init__(self, ready: Callable[[], Awaitable[None]]) -> None:
        self._ready = ready

    async def confirm(self, step: str) -> None:
        """Wait for the participant."""
        await self._ready()
        _LOG.info("step", step=step)

    def show(self, text: str) -> None:
        """Logged at debug level."""
        _LOG.debug("operator", text=text)


async def countdown(operator: Operator, seconds: float) -> None:
    """Show ``seconds`` counting down (whole seconds, the first one may be shorter)."""
    left = seconds
    while left > 0.0:
        operator.show(f"{math.ceil(left)}...")
        step = left - (math.ceil(left) - 1.0)
        await asyncio.sleep(step)
        left -= step
