"""Drive ``laserturret sim kobuki`` from outside, as any Kobuki client would.

Starts ``laserturret sim kobuki --status-interval 0.2`` as a process, opens its pty
with plain pyserial and answers every feedback packet with a Base Control (forward at
0.1 m/s), as the official driver does. It checks that the simulator's status lines
show the pose moving, sends ``unplug 1`` on the simulator's standard input, waits for
the link to come back, reopens it and checks that the wheel encoders continued (the
robot kept its counters and kept driving, as with a pulled cable) instead of starting
over. Prints one JSON line; exits 0 when every check passed, 1 otherwise.

    .venv/bin/python scripts/drive_sim_kobuki.py
"""

from __future__ import annotations

import json
import os
import queue
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import serial

from laserturret.devices.kobuki.codec import (
    BaseControl,
    BasicSensorData,
    PacketFinder,
    decode_feedback,
    encode_packet,
)
from laserturret.devices.kobuki.odometry import TICK_TO_M

SPEED_MM_S = 100
#: Drive this long before the unplug; the status lines come every 0.2 s.
DRIVE_S = 1.5
UNPLUG_S = 1.0
#: Longest wait for the simulator to come up or for the link to come back.
WAIT_S = 20.0
#: The base's top wheel speed bounds how far the counters can move in a given time.
TOP_SPEED_MPS = 0.7


def _encoders(port: serial.Serial, finder: PacketFinder, reply: bytes,
              until_s: float) -> tuple[int, int] | None:
    """Answer feedback packets until ``until_s``; the last encoders seen."""
    last: tuple[int, int] | None = None
    while time.monotonic() < until_s:
        for payload in finder.feed(port.read(256)):
            port.write(reply)
            for item in decode_feedback(payload).items:
                if isinstance(item, BasicSensorData):
                    last = (item.left_encoder, item.right_encoder)
    return last


def _first_encoders(link: Path, reply: bytes, deadline_s: float) -> tuple[int, int]:
    """Reopen ``link`` once it is back and return the encoders of the first packet."""
    while time.monotonic() < deadline_s:
        try:
            port = serial.Serial(str(link), 115200, timeout=0.1)
        except (serial.SerialException, OSError):
            time.sleep(0.05)
            continue
        with port:
            finder = PacketFinder()
            while time.monotonic() < deadline_s:
                try:
                    chunk = port.read(256)
                except (serial.SerialException, OSError):
                    break
                for payload in finder.feed(chunk):
                    port.write(reply)
                    for item in decode_feedback(payload).items:
                        if isinstance(item, BasicSensorData):
                            return item.left_encoder, item.right_encoder
    raise TimeoutError("the link did not come back")


def _statuses(stream: Any, out: queue.Queue[dict[str, Any]]) -> None:
    for line in stream:
        if line.startswith("{"):
            out.put(json.loads(line))


def main() -> int:
    """Run the checks; print one JSON line."""
    report: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        link = Path(tmp) / "kobuki"
        proc = subprocess.Popen(
            [sys.executable, "-m", "laserturret", "--log-level", "warning", "sim", "kobuki",
             "--status-interval", "0.2", "--link", str(link)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
            text=True, env={**os.environ})
        assert proc.stdin is not None and proc.stdout is not None
        try:
            report = _drive(proc, link)
        except (RuntimeError, TimeoutError, OSError, serial.SerialException) as err:
            report = {"error": f"{type(err).__name__}: {err}"}
        finally:
            proc.stdin.close()
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    report["ok"] = bool(report.get("pose_moved") and report.get("encoders_continuous"))
    print(json.dumps(report))
    return 0 if report["ok"] else 1


def _drive(proc: subprocess.Popen[str], link: Path) -> dict[str, Any]:
    assert proc.stdin is not None and proc.stdout is not None
    if proc.stdout.readline().strip() != str(link):
        raise RuntimeError("the simulator did not print its link")
    statuses: queue.Queue[dict[str, Any]] = queue.Queue()
    threading.Thread(target=_statuses, args=(proc.stdout, statuses), daemon=True).start()
    reply = encode_packet(BaseControl(SPEED_MM_S, 0))
    with serial.Serial(str(link), 115200, timeout=0.05) as port:
        before = _encoders(port, PacketFinder(), reply, time.monotonic() + DRIVE_S)
        seen = []
        while not statuses.empty():
            seen.append(statuses.get())
        x_m = [s["pose"]["x_m"] for s in seen]
        proc.stdin.write(f"unplug {UNPLUG_S}\n")
        proc.stdin.flush()
        t_unplug = time.monotonic()
    after = _first_encoders(link, reply, time.monotonic() + WAIT_S)
    away_s = time.monotonic() - t_unplug
    if before is None:
        raise RuntimeError("no feedback before the unplug")
    # The counters went on from where they were: forward by about the distance driven
    # while unplugged (never back to the power-on count, never backwards, never more
    # than the top speed allows).
    moved = [(a - b) & 0xFFFF for a, b in zip(after, before, strict=True)]
    most = (away_s + 0.5) * TOP_SPEED_MPS / TICK_TO_M
    continuous = all(0 < m <= most for m in moved)
    return {
        "status_lines": len(seen),
        "pose_x_m": x_m,
        "pose_moved": len(x_m) >= 2 and x_m[-1] > x_m[0] + 0.02,
        "encoders_before_unplug": list(before),
        "encoders_after_replug": list(after),
        "ticks_while_unplugged": moved,
        "seconds_away": round(away_s, 3),
        "encoders_continuous": continuous,
    }


if __name__ == "__main__":
    sys.exit(main())
