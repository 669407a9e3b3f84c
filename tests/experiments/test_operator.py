"""The operator: Enter on the terminal (typed ahead, end of input), the countdown, the
simulated operator waiting for the participant."""

from __future__ import annotations

import asyncio
import contextlib
import io
import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from laserturret.experiments.operator import (
    ExperimentAborted,
    SimulatedOperator,
    TerminalOperator,
    countdown,
)


@pytest.fixture
def pipe() -> Iterator[tuple[int, int]]:
    r, w = os.pipe()
    yield r, w
    for fd in (r, w):
        with contextlib.suppress(OSError):  # a test closed it already
            os.close(fd)


async def test_enter_confirms_and_lines_typed_ahead_are_kept(pipe: tuple[int, int]) -> None:
    r, w = pipe
    out = io.StringIO()
    op = TerminalOperator(r, out)
    os.write(w, b"\n\n")
    await op.confirm("step one")
    await op.confirm("step two")
    waiting = asyncio.ensure_future(op.confirm("step three"))
    await asyncio.sleep(0.05)
    assert not waiting.done()  # no line left: it waits for the operator
    os.write(w, b"go\n")
    await asyncio.wait_for(waiting, 10.0)
    assert out.getvalue().splitlines() == ["step one [Enter]", "step two [Enter]",
                                           "step three [Enter]"]


async def test_end_of_input_aborts_the_experiment(pipe: tuple[int, int]) -> None:
    r, w = pipe
    op = TerminalOperator(r, io.StringIO())
    os.close(w)
    with pytest.raises(ExperimentAborted, match="end of input"):
        await op.confirm("step")


async def test_a_stop_ends_the_wait_for_enter(pipe: tuple[int, int]) -> None:
    op = TerminalOperator(pipe[0], io.StringIO())
    waiting = asyncio.ensure_future(op.confirm("step"))
    await asyncio.sleep(0.02)
    waiting.cancel()
    with pytest.raises(asyncio.CancelledError):
        await waiting


async def test_countdown_shows_whole_seconds() -> None:
    shown: list[str] = []

    class Recorder:
        async def confirm(self, step: str) -> None:
            raise AssertionError("a countdown asks nothing")

        def show(self, text: str) -> None:
            shown.append(text)

    await countdown(Recorder(), 0.05)
    assert shown == ["1..."]
    shown.clear()
    await countdown(Recorder(), 0.0)
    assert shown == []


async def test_the_simulated_operator_waits_for_the_participant() -> None:
    ready = asyncio.Event()

    async def standing() -> None:
        await ready.wait()

    waiting = asyncio.ensure_future(SimulatedOperator(standing).confirm("stand"))
    await asyncio.sleep(0.02)
    assert not waiting.done()
    ready.set()
    await asyncio.wait_for(waiting, 10.0)


async def test_input_from_a_file_is_read_line_by_line(tmp_path: Path) -> None:
    steps = tmp_path / "enter.txt"
    steps.write_bytes(b"\n")
    with open(steps, "rb") as f:
        op = TerminalOperator(f.fileno(), io.StringIO())
        await op.confirm("one")
        with pytest.raises(ExperimentAborted):
            await op.confirm("two")
