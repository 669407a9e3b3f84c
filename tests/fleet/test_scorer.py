"""A fleet robot's identification: it draws while someone has no robot, publishes its
score, becomes the selecting person's, refuses another with a cue, is released.

The robot on its simulated servos and base, its fleet IMU following alice; two people's
hosts in this process (alice with rays, bob present), all on loopback."""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import AsyncIterator
from typing import Any

import pytest
import zenoh

from laserturret.config import Settings
from laserturret.devices.imu import LedPattern
from laserturret.fleet import keys
from laserturret.fleet.codec import (
    CueAction,
    CueMessage,
    IdScoreMessage,
    SelectMessage,
    decode,
    encode,
)
from laserturret.fleet.node import FleetNode
from laserturret.geometry.frames import Pose4
from laserturret.runtime.compose import build_devices, build_models
from laserturret.runtime.robot import Robot

from .helpers import peer_config
from .test_imu import Person, until


@pytest.fixture
async def alice(peer: zenoh.Session) -> AsyncIterator[Person]:
    p = Person(peer)
    try:
        yield p
    finally:
        await p.stop()


@pytest.fixture
async def robot_on_fleet(hub: tuple[int, zenoh.Session], alice: Person
                         ) -> AsyncIterator[tuple[Robot, FleetNode]]:
    settings = Settings(imu={"backend": "fleet", "stall_timeout_s": 60.0},
                        fleet=peer_config(hub[0], enabled=True, person_id="alice",
                                          robot_id="tb1", identify=True, ros=False))
    node = FleetNode(settings.fleet)
    robot = Robot(build_devices(settings, context=node), build_models(settings))
    alice.arrive()
    alice.start()
    await node.open()
    try:
        await robot.start()
        node.join(robot)
        tick = asyncio.get_running_loop().create_task(robot.run())
        try:
            yield robot, node
        finally:
            tick.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await tick
            await robot.close()
    finally:
        node.close()


def _collect(session: zenoh.Session, key: str) -> tuple[list[bytes], Any]:
    got: list[bytes] = []
    sub = session.declare_subscriber(key, lambda s: got.append(s.payload.to_bytes()))
    return got, sub


def _owner(session: zenoh.Session, robot: str) -> str | None:
    for reply in session.liveliness().get(f"{keys.ALIVE}/robot/{robot}/*", timeout=2.0):
        if reply.ok is not None:
            member = keys.parse_token(str(reply.ok.key_expr))
            if member is not None:
                return member.owner
    return "absent"


async def test_a_robot_draws_scores_is_chosen_refuses_another_and_is_released(
        hub: tuple[int, zenoh.Session], peer: zenoh.Session,
        robot_on_fleet: tuple[Robot, FleetNode]) -> None:
    robot, node = robot_on_fleet
    ident = node.identifier
    assert ident is not None
    scores, s_sub = _collect(hub[1], keys.score_key("tb1", "alice"))
    alice_cues, a_sub = _collect(hub[1], keys.cue_key("alice"))
    bob_cues, b_sub = _collect(hub[1], keys.cue_key("bob"))
    bob = peer.liveliness().declare_token(keys.person_token("bob"))
    select_alice = peer.declare_publisher(keys.select_key("alice"))
    select_bob = peer.declare_publisher(keys.select_key("bob"))
    try:
        # alice has no robot: tb1 draws its pattern and scores itself against her rays.
        await until(lambda: robot.intent.target is not None, 30.0)
        await until(lambda: len(scores) > 0, 30.0)
        score = decode(scores[-1])
        assert isinstance(score, IdScoreMessage) and score.pattern == 0
        assert score.n_pairs >= 5 and score.window_s == 2.0

        select_alice.put(encode(SelectMessage(1, time.time_ns(), "tb1", 0.5, 2.0)))
        await until(lambda: ident.owner == "alice")
        assert _owner(hub[1], "tb1") == "alice"
        await until(lambda: any(
            isinstance(c := decode(d), CueMessage) and c.action is CueAction.HAPTIC
            for d in alice_cues))

        # bob asks for alice's robot: refused, with a cue on his bracelet.
        select_bob.put(encode(SelectMessage(1, time.time_ns(), "tb1", 0.5, 2.0)))
        await until(lambda: ident.refusals == 1)
        await until(lambda: len(bob_cues) >= 2)
        cues = [c for c in map(decode, bob_cues) if isinstance(c, CueMessage)]
        assert {c.led for c in cues if c.action is CueAction.LED} == {LedPattern.ERROR}
        assert any(c.action is CueAction.HAPTIC for c in cues)
        assert ident.owner == "alice"

        # alice names nobody: tb1 is free again, and draws for whoever has no robot.
        select_alice.put(encode(SelectMessage(2, time.time_ns(), "")))
        await until(lambda: ident.owner is None)
        assert _owner(hub[1], "tb1") is None
        select_alice.put(b"junk")
        await until(lambda: ident.selects.dropped_total == 1)
    finally:
        for sub in (s_sub, a_sub, b_sub):
            sub.undeclare()  # type: ignore[no-untyped-call]
        select_alice.undeclare()
        select_bob.undeclare()
        bob.undeclare()  # type: ignore[no-untyped-call]


async def test_a_new_owner_does_not_steer_through_the_last_persons_estimate(
        hub: tuple[int, zenoh.Session], peer: zenoh.Session,
        robot_on_fleet: tuple[Robot, FleetNode]) -> None:
    # The estimate under the default person is the followed person's: it stays when
    # they select the robot themselves, and goes when someone else becomes the owner
    # (their rays would otherwise be read through alice's frame).
    robot, node = robot_on_fleet
    ident = node.identifier
    assert ident is not None
    bob = peer.liveliness().declare_token(keys.person_token("bob"))
    select_alice = peer.declare_publisher(keys.select_key("alice"))
    select_bob = peer.declare_publisher(keys.select_key("bob"))
    try:
        robot.frames.set_relloc(Pose4(2.0, 1.0, 0.0, 0.3), time.monotonic_ns())
        select_alice.put(encode(SelectMessage(1, time.time_ns(), "tb1", 0.5, 2.0)))
        await until(lambda: ident.owner == "alice")
        assert robot.frames.odom_in_human is not None
        select_alice.put(encode(SelectMessage(2, time.time_ns(), "")))
        await until(lambda: ident.owner is None)
        assert robot.frames.odom_in_human is not None  # nobody else followed yet
        select_bob.put(encode(SelectMessage(1, time.time_ns(), "tb1", 0.5, 2.0)))
        await until(lambda: ident.owner == "bob")
        assert robot.frames.odom_in_human is None
        assert node.imu is not None and node.imu.person == "bob"
    finally:
        select_alice.undeclare()
        select_bob.undeclare()
        bob.undeclare()  # type: ignore[no-untyped-call]
