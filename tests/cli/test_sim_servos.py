"""``laserturret sim servos``: a real process serving a pty the SDK can use."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import dynamixel_sdk as sdk
import pytest

from laserturret.cli import main
from laserturret.devices.dynamixel.profiles import PROFILES
from laserturret.sim.pty import Pty

REPO = Path(__file__).resolve().parents[2]


def _wait_for_link(link: Path, proc: subprocess.Popen[str], timeout_s: float = 20.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not link.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "simulator did not come up"
        time.sleep(0.05)


@pytest.mark.parametrize(("profile", "sig"), [("ax12", signal.SIGINT),
                                               ("mx64-p2", signal.SIGTERM)])
def test_sim_servos_serves_the_sdk_and_exits_cleanly(tmp_path: Path, profile: str,
                                                     sig: signal.Signals) -> None:
    link = tmp_path / "ttyDXL"
    env = {**os.environ, "PYTHONPATH": str(REPO / "src")}
    proc = subprocess.Popen(
        [sys.executable, "-m", "laserturret", "--log-format", "json", "sim", "servos",
         "--profile", profile, "--link", str(link)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        _wait_for_link(link, proc)
        port = sdk.PortHandler(str(link))
        assert port.setBaudRate(PROFILES[profile].default_baud)
        ph = sdk.PacketHandler(1.0 if PROFILES[profile].protocol == 1 else 2.0)
        for dxl_id in (1, 2):
            # A few tries: the SDK allows 34 ms per reply and the machine may be busy.
            models = [ph.ping(port, dxl_id)[0] for _ in range(20)]
            assert PROFILES[profile].model_number in models
        port.closePort()
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0
    assert str(link) in out
    assert not link.exists()


def test_refuses_to_replace_a_regular_file(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "precious"
    f.write_text("keep me")
    assert main(["sim", "servos", "--link", str(f)]) == 2
    assert "not a symlink" in capsys.readouterr().err
    assert f.read_text() == "keep me"


def test_link_in_a_missing_directory_exits_2(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    link = tmp_path / "no" / "such" / "dir" / "tty"
    assert main(["sim", "servos", "--link", str(link)]) == 2
    err = capsys.readouterr().err
    assert str(link.parent) in err and "does not exist" in err and "Traceback" not in err


def test_a_second_simulator_on_a_held_link_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    link = tmp_path / "ttyDXL"
    # The first simulator's adapter: what a running `sim servos` holds.
    with Pty(link):
        target = os.readlink(link)
        assert main(["sim", "servos", "--link", str(link)]) == 2
        err = capsys.readouterr().err
        assert f"link {link} is held by another simulator (pid {os.getpid()})" in err
        assert os.readlink(link) == target  # nothing taken over
    # Once the first is gone, the link is free again.
    with Pty(link):
        assert link.is_symlink()


def test_status_lines_and_fault_commands_on_stdin(tmp_path: Path) -> None:
    link = tmp_path / "ttyDXL"
    env = {**os.environ, "PYTHONPATH": str(REPO / "src")}
    proc = subprocess.Popen(
        [sys.executable, "-m", "laserturret", "--log-format", "json", "sim", "servos",
         "--profile", "mx64-p2", "--link", str(link), "--status-interval", "0.05"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=env)
    assert proc.stdin is not None and proc.stdout is not None
    try:
        assert str(link) in proc.stdout.readline()
        status = json.loads(proc.stdout.readline())
        for key in ("t_s", "servos", "instructions", "bad_checksums"):
            assert key in status, key
        assert set(status["servos"]) == {"1", "2"}
        assert set(status["servos"]["1"]) >= {"position_deg", "goal_deg", "torque"}
        port = sdk.PortHandler(str(link))
        # The simulated bus answers only at its servos' baud (the MX-64 2.0 default).
        assert port.openPort() and port.setBaudRate(57600)
        ph = sdk.PacketHandler(2.0)
        # drop 1: the next status packet is lost, so a ping goes unanswered once.
        proc.stdin.write("drop 1\nbogus 3\n")
        proc.stdin.flush()
        while json.loads(proc.stdout.readline())["replies_dropped"] == 0:
            ph.ping(port, 1)
        assert any(ph.ping(port, 1)[1] == sdk.COMM_SUCCESS for _ in range(20))
        port.closePort()
        proc.stdin.write("unplug 0.2\n")
        proc.stdin.flush()
        while json.loads(proc.stdout.readline())["plugged"]:
            pass
        while not json.loads(proc.stdout.readline())["plugged"]:
            pass
        assert link.is_symlink()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0
    assert "'bogus 3': unknown command" in err and "Traceback" not in err
