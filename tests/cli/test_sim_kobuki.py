"""``laserturret sim kobuki``: serves a pty until SIGINT/SIGTERM, then exits cleanly."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import serial

from laserturret.cli import main
from laserturret.devices.kobuki.codec import BasicSensorData, PacketFinder, decode_feedback

SRC = Path(__file__).resolve().parents[2] / "src"


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_serves_until_signalled(tmp_path: Path, sig: signal.Signals) -> None:
    link = tmp_path / "kobuki"
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "laserturret", "--log-format", "json", "sim", "kobuki",
         "--link", str(link)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == str(link)
        with serial.Serial(str(link), 115200, timeout=2.0) as port:
            finder = PacketFinder()
            payloads: list[bytes] = []
            while not payloads:
                payloads = finder.feed(port.read(100))
        assert isinstance(decode_feedback(payloads[0]).items[0], BasicSensorData)
        proc.send_signal(sig)
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert not link.exists()


def test_refuses_to_replace_a_regular_file(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "precious"
    f.write_text("keep me")
    assert main(["sim", "kobuki", "--link", str(f)]) == 2
    assert "not a symlink" in capsys.readouterr().err
    assert f.read_text() == "keep me"


def test_link_in_a_missing_directory_exits_2(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    link = tmp_path / "missing" / "kobuki"
    assert main(["sim", "kobuki", "--link", str(link)]) == 2
    err = capsys.readouterr().err
    assert str(link.parent) in err and "does not exist" in err and "Traceback" not in err
