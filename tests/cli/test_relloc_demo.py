"""``laserturret relloc demo``: the whole chain on the simulated devices, in real time."""

from __future__ import annotations

import json

import pytest

from laserturret.cli import main


def test_demo_localizes_the_simulated_person(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["--log-level", "warning", "relloc", "demo", "--seed", "2", "--json"])
    report = json.loads(capsys.readouterr().out)
    assert code == 0
    assert report["accepted"] is True
    # Each of the 250 ticks commanded its dot, or was skipped as an overrun (the overruns
    # also count the ticks of the held tail).
    assert report["dots_commanded"] <= 250 <= report["dots_commanded"] + report["tick_overruns"]
    # The bus contract: a command not yet sent is superseded by the next, never queued,
    # and the newest is always sent; the mark after the shape is one more command.
    assert 0 < report["servo_syncwrites"] <= report["dots_commanded"] + 1
    # Every pair is a ray matched with a dot; how many rays arrive depends on how much
    # CPU the emulated bracelet got, which a loaded machine decides.
    assert 0 < report["n_pairs"] <= report["rays"]
    assert report["user_error_m"] < 0.3
    assert 0.1 < report["lag_s"] < 0.4  # the person trails the dot by 0.25 s
    assert report["marked_user_base_m"] is not None


@pytest.mark.parametrize("bad", [["--seed", "-1"], ["--noise-deg", "-2"], ["--lag", "nan"],
                                 ["--noise-deg", "inf"], ["--noise-deg", "nan"],
                                 ["--lag", "inf"]])
def test_bad_participant_is_a_usage_error(
    bad: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["relloc", "demo", *bad]) == 2
    assert "relloc demo" in capsys.readouterr().err
