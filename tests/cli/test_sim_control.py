"""What the simulators' command lines share: fault-command arguments, the status loop."""

from __future__ import annotations

import asyncio
import io
import json

import pytest

from laserturret.cli.sim_control import CommandError, count, seconds, serve


@pytest.mark.parametrize(("words", "message"), [
    (["junk"], "one count"), (["junk", "x"], "whole number"), (["drop", "0"], "1 to"),
    (["junk", "1", "2"], "one count")])
def test_bad_counts_are_named(words: list[str], message: str) -> None:
    with pytest.raises(CommandError, match=message):
        count(words)


@pytest.mark.parametrize("text", ["nan", "inf", "-1", "0", "1e9", "soon"])
def test_bad_unplug_seconds_are_refused(text: str) -> None:
    with pytest.raises(CommandError, match="unplug"):
        seconds(["unplug", text])
    assert seconds(["unplug", "0.5"]) == 0.5


async def test_status_lines_without_a_usable_stdin(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr("sys.stdin", io.StringIO("unplug 1\n"))  # no file descriptor
    stop = asyncio.Event()
    lines = 0

    def status() -> dict[str, object]:
        nonlocal lines
        lines += 1
        if lines == 3:
            stop.set()
        return {"n": lines}

    def handle(words: list[str]) -> str:
        raise AssertionError("no command can arrive")

    async with asyncio.timeout(30.0):
        await serve(stop, status, handle, 0.01)
    out = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert out == [{"n": 1}, {"n": 2}, {"n": 3}]
