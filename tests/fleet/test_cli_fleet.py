"""``laserturret fleet status``, ``fleet run`` and ``bracelet`` on loopback."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import zenoh

from laserturret.cli import main
from laserturret.devices.imu import LedPattern
from laserturret.fleet import keys
from laserturret.fleet.codec import (
    CueAction,
    CueMessage,
    IdScoreMessage,
    RayMessage,
    SelectMessage,
    decode,
    encode,
)

from .helpers import end_process, free_port

SRC = str(Path(__file__).resolve().parents[2] / "src")


def test_status_with_an_unreachable_endpoint_is_exit_3_naming_it(
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("LASERTURRET_FLEET__CONNECT_TIMEOUT_S", "0.5")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    assert main(["fleet", "status", "--connect", endpoint]) == 3
    err = capsys.readouterr().err
    assert endpoint in err and "Traceback" not in err


def test_a_fleet_robot_with_an_unreachable_endpoint_is_exit_3_naming_it(
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("LASERTURRET_FLEET__CONNECT_TIMEOUT_S", "0.5")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    assert main(["--log-level", "error", "fleet", "run", "draw", "--connect", endpoint]) == 3
    assert endpoint in capsys.readouterr().err


def test_a_bad_endpoint_is_exit_2_naming_it(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["fleet", "status", "--connect", "127.0.0.1:7447"]) == 2
    assert "'127.0.0.1:7447' is not a Zenoh endpoint" in capsys.readouterr().err


def test_status_lists_robots_and_people_with_their_owners(
        hub: tuple[int, zenoh.Session], capsys: pytest.CaptureFixture[str]) -> None:
    port, session = hub
    live = session.liveliness()
    tokens = [live.declare_token(keys.person_token("alice")),
              live.declare_token(keys.person_token("bob")),
              live.declare_token(keys.robot_token("tb1", "alice")),
              live.declare_token(keys.robot_token("tb2", None)),
              live.declare_token("laserturret/alive/drone/d1")]
    try:
        assert main(["fleet", "status", "--connect", f"tcp/127.0.0.1:{port}", "--json"]) == 0
        report = json.loads(capsys.readouterr().out)
        assert report["robots"] == [{"id": "tb1", "owner": "alice"},
                                    {"id": "tb2", "owner": None}]
        assert report["people"] == [{"id": "alice", "robots": ["tb1"]},
                                    {"id": "bob", "robots": []}]
        assert report["foreign"] == 1
        assert main(["fleet", "status", "--connect", f"tcp/127.0.0.1:{port}"]) == 0
        text = capsys.readouterr().out
        assert re.search(r"robot\s+tb1\s+owner alice", text)
        assert re.search(r"person\s+alice\s+robots tb1", text)
    finally:
        for token in tokens:
            token.undeclare()


def _bracelet(person: str, port: int, lines: list[str]
              ) -> tuple[subprocess.Popen[bytes], threading.Thread]:
    """``laserturret bracelet`` for ``person`` on the hub at ``port``, its output (JSON
    log lines, then the summary) read into ``lines`` by the returned thread."""
    proc = subprocess.Popen([sys.executable, "-m", "laserturret", "--log-format", "json",
                             "bracelet", "--person-id", person, "--connect",
                             f"tcp/127.0.0.1:{port}", "--json"],
                            env=dict(os.environ, PYTHONPATH=SRC), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT)
    assert proc.stdout is not None
    out = proc.stdout
    reader = threading.Thread(target=lambda: lines.extend(
        line.decode(errors="replace") for line in iter(out.readline, b"")))
    reader.start()
    return proc, reader


def test_the_bracelet_publishes_rays_and_presence_plays_cues_and_leaves_cleanly(
        hub: tuple[int, zenoh.Session]) -> None:
    port, session = hub
    rays: list[bytes] = []
    kinds: list[str] = []
    lines: list[str] = []  # its log and then its summary, one JSON object a line
    sub = session.declare_subscriber(keys.ray_key("carol"),
                                     lambda s: rays.append(s.payload.to_bytes()))
    presence = session.liveliness().declare_subscriber(
        keys.person_token("carol"), lambda s: kinds.append(str(s.kind)), history=True)
    cue = session.declare_publisher(keys.cue_key("carol"))
    proc, reader = _bracelet("carol", port, lines)

    def wait(cond: Callable[[], bool], what: str) -> None:
        deadline = time.monotonic() + 60.0
        while not cond():
            assert time.monotonic() < deadline and proc.poll() is None, what
            time.sleep(0.05)

    try:
        wait(lambda: len(rays) >= 20 and "SampleKind.PUT" in kinds, "no rays in time")
        message = decode(rays[-1])
        assert isinstance(message, RayMessage)
        assert abs(message.stamp_ns - time.time_ns()) < 3600 * 10**9  # a wall-clock stamp
        cue.put(b"not a cue")
        cue.put(encode(CueMessage(1, time.time_ns(), CueAction.HAPTIC, LedPattern.OFF,
                                  0.05, 50.0)))
        wait(lambda: any('"cue played"' in line for line in lines), "the cue not played")
        os.kill(proc.pid, signal.SIGTERM)
        proc.wait(30)
        reader.join(30)
        assert proc.returncode == 0
        summary = json.loads(lines[-1])
        assert summary["person_id"] == "carol" and summary["rays"] >= 20
        assert summary["cues"] == 1 and summary["cues_dropped"] == 1
        wait_s = time.monotonic() + 20.0
        while "SampleKind.DELETE" not in kinds:
            assert time.monotonic() < wait_s, "the person never left"
            time.sleep(0.02)
    finally:
        end_process(proc)
        reader.join(30)
        cue.undeclare()
        sub.undeclare()
        presence.undeclare()


def test_the_bracelet_chooses_the_robot_whose_scores_lead(
        hub: tuple[int, zenoh.Session]) -> None:
    # The person's side of identification runs on the bracelet's host: two robots
    # present and scoring the person's rays (as their daemons do), the lower score by
    # more than the margin is asked for, over Zenoh, and nobody else.
    port, session = hub
    selects: list[bytes] = []
    lines: list[str] = []
    sub = session.declare_subscriber(keys.select_key("dave"),
                                     lambda s: selects.append(s.payload.to_bytes()))
    tokens = [session.liveliness().declare_token(keys.robot_token(robot, None))
              for robot in ("tb1", "tb2")]
    scores = {robot: session.declare_publisher(keys.score_key(robot, "dave"))
              for robot in ("tb1", "tb2")}
    proc, reader = _bracelet("dave", port, lines)
    try:
        deadline = time.monotonic() + 60.0
        seq = 0
        while not selects:
            assert time.monotonic() < deadline and proc.poll() is None, "nothing selected"
            seq += 1
            for robot, residual in (("tb1", 2.0), ("tb2", 6.0)):
                scores[robot].put(encode(IdScoreMessage(
                    seq, time.time_ns(), residual, 100, 5.0, 0.0, (1.0, 2.0, 0.0, 0.3), 0)))
            time.sleep(0.1)
        chosen = decode(selects[0])
        assert isinstance(chosen, SelectMessage)
        assert chosen.robot == "tb1"
        assert chosen.residual_deg == pytest.approx(2.0)
        assert chosen.margin_deg == pytest.approx(4.0)
        os.kill(proc.pid, signal.SIGTERM)
        proc.wait(30)
        reader.join(30)
        assert proc.returncode == 0
        assert any('"robot selected"' in line and '"tb1"' in line for line in lines)
        assert all(isinstance(m, SelectMessage) and m.robot == "tb1"
                   for m in map(decode, selects))
    finally:
        end_process(proc)
        reader.join(30)
        for publisher in scores.values():
            publisher.undeclare()
        for token in tokens:
            token.undeclare()
        sub.undeclare()
