"""``laserturret experiment``: both experiments with two simulated participants, then
``laserturret report`` on their recordings; bad flags and existing recordings exit 2."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from laserturret.cli import COMMAND_MODULES

from .figures import matplotlib_fonts  # noqa: F401 - the autouse fixture, applied here
from .figures import run_cli as _run


def test_experiment_is_registered() -> None:
    assert "experiment" in COMMAND_MODULES


def test_pointing_feedback_with_two_participants_then_the_report(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "runs"
    code, stdout, err = _run(capsys, "--log-level", "warning", "experiment",
                             "pointing-feedback", "--participants", "2", "--targets", "1",
                             "--repetitions", "1", "--phase-s", "2", "--countdown-s", "0.2",
                             "--seed", "4", "--out", str(out), "--json")
    assert code == 0, err
    s = json.loads(stdout)
    assert s["completed"] and s["participants"] == 2 and not s["interrupted"]
    files = sorted(out.glob("*.mcap"))
    assert [f.name for f in files] == ["pointing-feedback-p01.mcap", "pointing-feedback-p02.mcap"]
    assert all(x["recording_status"] == "closed" and x["safe_shutdown"] for x in s["sessions"])
    code, stdout, err = _run(capsys, "report", *map(str, files), "--out",
                             str(tmp_path / "report"), "--json")
    assert code == 0, err
    r = json.loads(stdout)
    assert r["pointing_participants"] == 2 and r["pointing_trials_feedback"] == 2
    # The report reads the recordings to the same numbers the experiment printed.
    for key in ("median_final_distance_no_feedback_m", "median_final_distance_feedback_m"):
        assert r[key] == pytest.approx(s[key], abs=1e-3)
    assert r["median_final_distance_feedback_m"] < 0.15
    assert (tmp_path / "report" / "fig_4_4_mean_distance.png").exists()


def test_relloc_with_two_participants_then_the_report(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "runs"
    code, stdout, err = _run(capsys, "--log-level", "warning", "experiment", "relloc",
                             "--participants", "2", "--positions", "1", "--countdown-s", "0.2",
                             "--out", str(out), "--json")
    assert code == 0, err
    s = json.loads(stdout)
    assert s["completed"] and s["relloc_trials"] == 2
    files = sorted(out.glob("*.mcap"))
    assert len(files) == 2
    code, stdout, err = _run(capsys, "report", *map(str, files), "--out",
                             str(tmp_path / "report"), "--json")
    assert code == 0, err
    r = json.loads(stdout)
    assert r["relloc_participants"] == 2 and r["relloc_trials"] == 2
    assert r["relloc_mean_error_m"] == pytest.approx(s["relloc_mean_error_m"], abs=1e-3)
    assert (tmp_path / "report" / "relloc_positions.png").exists()


@pytest.mark.parametrize(("argv", "flag"), [
    (["pointing-feedback", "--participants", "0"], "--participants"),
    (["pointing-feedback", "--targets", "4"], "--targets"),
    (["pointing-feedback", "--repetitions", "0"], "--repetitions"),
    (["pointing-feedback", "--phase-s", "nan"], "--phase-s"),
    (["relloc", "--positions", "10"], "--positions"),
    (["relloc", "--countdown-s", "-1"], "--countdown-s"),
    (["relloc", "--seed", "-1"], "--seed"),
])
def test_bad_flags_exit_2_naming_the_flag(argv: list[str], flag: str, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _run(capsys, "experiment", *argv, "--out", str(tmp_path))
    assert code == 2
    assert flag in err and "Traceback" not in err
    assert not list(tmp_path.iterdir())  # nothing started, nothing written


def test_an_existing_recording_is_never_overwritten(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    old = tmp_path / "relloc-p02.mcap"
    old.write_bytes(b"keep me")
    code, _, err = _run(capsys, "experiment", "relloc", "--participants", "2",
                        "--out", str(tmp_path))
    assert code == 2 and str(old) in err
    assert old.read_bytes() == b"keep me"


def test_out_must_be_a_directory(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "file"
    f.write_text("")
    code, _, err = _run(capsys, "experiment", "relloc", "--out", str(f))
    assert code == 2 and "not a directory" in err
