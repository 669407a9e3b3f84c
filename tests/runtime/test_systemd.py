"""sd_notify over a real datagram socket: READY, WATCHDOG at the period, STOPPING."""

from __future__ import annotations

import socket
from collections.abc import Iterator
from pathlib import Path

import pytest

from laserturret.runtime.systemd import Notifier


@pytest.fixture
def manager(tmp_path: Path) -> Iterator[tuple[socket.socket, str]]:
    path = str(tmp_path / "notify")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    sock.settimeout(2.0)
    yield sock, path
    sock.close()


def test_ready_watchdog_and_stopping_reach_the_manager(
        manager: tuple[socket.socket, str]) -> None:
    sock, path = manager
    n = Notifier({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "2000000"})
    assert n.enabled and n.watchdog_period_ns == 500_000_000
    n.ready()
    assert sock.recv(64) == b"READY=1"
    n.feed(10_000_000_000)
    assert sock.recv(64) == b"WATCHDOG=1"
    n.feed(10_400_000_000)  # within the period: nothing sent
    n.feed(10_500_000_000)
    assert sock.recv(64) == b"WATCHDOG=1"
    n.stopping()
    assert sock.recv(64) == b"STOPPING=1"
    n.close()


def test_without_a_manager_every_call_is_a_no_op() -> None:
    n = Notifier({})
    assert not n.enabled and n.watchdog_period_ns is None
    n.ready()
    n.feed(0)
    n.stopping()
    n.close()


def test_a_watchdog_meant_for_another_process_is_ignored(
        manager: tuple[socket.socket, str]) -> None:
    _, path = manager
    n = Notifier({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "1000", "WATCHDOG_PID": "1"})
    assert n.watchdog_period_ns is None
    n.close()


def test_the_shipped_unit_is_accepted_by_systemd_analyze(tmp_path: Path) -> None:
    import shutil
    import subprocess
    import sys

    analyze = shutil.which("systemd-analyze")
    if analyze is None:
        pytest.skip("systemd-analyze is not installed")
    unit = (Path(__file__).parents[2] / "deploy" / "laserturret.service").read_text()
    assert "Type=notify" in unit and "WatchdogSec=" in unit and "User=laserturret" in unit
    for key in ("NoNewPrivileges=yes", "ProtectSystem=strict", "PrivateTmp=yes",
                "Restart=on-failure"):
        assert key in unit
    exe = Path(sys.executable).with_name("laserturret")
    local = tmp_path / "laserturret.service"
    local.write_text(unit.replace("/opt/laserturret/venv/bin/laserturret", str(exe)))
    result = subprocess.run([analyze, "verify", str(local)], capture_output=True, text=True,
                            check=False, timeout=60)
    problems = [line for line in result.stderr.splitlines() if "laserturret" in line]
    assert result.returncode == 0 and not problems, result.stderr
