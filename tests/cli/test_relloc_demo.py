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
    # Every dot went to the bus as one SyncWrite; the bracelet streamed at 50 Hz.
    # (a skipped tick skips its dot; the overruns also count the ticks of the held tail)
    assert report["dots_commanded"] <= 250 <= report["dots_commanded"] + report["tick_overruns"]
    assert report["servo_syncwrites"] >= report["dots_commanded"]
    assert report["rays"] >= 240
    # The last dot is held after the shape: the trailing user's last rays pair with it.
    assert report["n_pairs"] > report["dots_commanded"]
    assert report["user_error_m"] < 0.3
    assert 0.1 < report["lag_s"] < 0.4  # the person trails the dot by 0.25 s
    assert report["marked_user_base_m"] is not None


@pytest.mark.parametrize("bad", [["--seed", "-1"], ["--noise-deg", "-2"], ["--lag", "nan"]])
def test_bad_participant_is_a_usage_error(
    bad: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["relloc", "demo", *bad]) == 2
    assert "relloc demo" in capsys.readouterr().err
