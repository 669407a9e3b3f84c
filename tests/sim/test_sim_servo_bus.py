"""The simulated servo bus: the real dynamixel-sdk against it, per profile, plus raw bytes."""

from __future__ import annotations

import os
import select
import termios
import time
from collections.abc import Iterator
from pathlib import Path

import dynamixel_sdk as sdk
import pytest

from laserturret.devices.dynamixel.codec import (
    BROADCAST_ID,
    Inst,
    Instruction,
    P1Error,
    PacketFinder,
    Status,
    encode_instruction,
    read_params,
    sync_write_params,
    write_params,
)
from laserturret.devices.dynamixel.profiles import AX12, MX64_P1, MX64_P2, PROFILES, ServoProfile
from laserturret.sim.servo_bus import Faults, SimServo, SimServoBus, ThreadedSimServoBus

PROFILE_KEYS = list(PROFILES)


@pytest.fixture(params=PROFILE_KEYS)
def profile(request: pytest.FixtureRequest) -> ServoProfile:
    return PROFILES[request.param]


@pytest.fixture
def sim(profile: ServoProfile, tmp_path: Path) -> Iterator[ThreadedSimServoBus]:
    runner = ThreadedSimServoBus(SimServoBus(profile, link=tmp_path / "ttyDXL"))
    with runner:
        yield runner
    assert not (tmp_path / "ttyDXL").exists()


# Extra reply window on top of the SDK's 34 ms, which assumes hardware: here the simulator
# shares this process (and maybe a loaded machine), so a reply can be late without being
# lost. Tests that expect a timeout only get slower.
EXTRA_REPLY_WINDOW_MS = 1000.0


class PatientPort(sdk.PortHandler):  # type: ignore[misc]
    """The SDK's PortHandler with a longer reply window, polling without spinning."""

    def setPacketTimeout(self, packet_length: int) -> None:
        super().setPacketTimeout(packet_length)
        self.packet_timeout += EXTRA_REPLY_WINDOW_MS

    def setupPort(self, cflag_baud: int) -> bool:
        ok: bool = super().setupPort(cflag_baud)
        self.ser.timeout = 0.001  # sleep in select() between polls, as the driver does
        return ok


@pytest.fixture
def sdk_port(sim: ThreadedSimServoBus) -> Iterator[sdk.PortHandler]:
    port = PatientPort(sim.bus.path)
    assert port.setBaudRate(sim.bus.profile.default_baud)
    yield port
    port.closePort()


def handler(profile: ServoProfile) -> sdk.Protocol1PacketHandler:
    return sdk.PacketHandler(1.0 if profile.protocol == 1 else 2.0)


# --- the real SDK, every profile -------------------------------------------------------


def test_sdk_ping_reads_model_number(profile: ServoProfile, sdk_port: sdk.PortHandler) -> None:
    ph = handler(profile)
    for dxl_id in (1, 2):
        model, result, error = ph.ping(sdk_port, dxl_id)
        assert (model, result, error) == (profile.model_number, sdk.COMM_SUCCESS, 0)
    assert ph.ping(sdk_port, 3)[1] == sdk.COMM_RX_TIMEOUT


def test_sdk_read_and_write(profile: ServoProfile, sdk_port: sdk.PortHandler) -> None:
    ph = handler(profile)
    pos = ph.read2ByteTxRx(sdk_port, 1, profile.present_position.address)
    assert pos == (profile.center_tick, sdk.COMM_SUCCESS, 0)
    delay = profile.reg("return_delay_time").address
    assert ph.write1ByteTxRx(sdk_port, 2, delay, 10) == (sdk.COMM_SUCCESS, 0)
    assert ph.read1ByteTxRx(sdk_port, 2, delay) == (10, sdk.COMM_SUCCESS, 0)
    # Out of range: refused with an error bit, nothing written.
    result, error = ph.write1ByteTxRx(sdk_port, 2, delay, 255)
    assert result == sdk.COMM_SUCCESS and error != 0
    assert ph.read1ByteTxRx(sdk_port, 2, delay)[0] == 10


def test_sdk_sync_write_moves_both_goals(profile: ServoProfile, sim: ThreadedSimServoBus,
                                         sdk_port: sdk.PortHandler) -> None:
    ph = handler(profile)
    goal = profile.goal_position
    group = sdk.GroupSyncWrite(sdk_port, ph, goal.address, goal.size)
    assert group.addParam(1, list((600).to_bytes(goal.size, "little")))
    assert group.addParam(2, list((700).to_bytes(goal.size, "little")))
    assert group.txPacket() == sdk.COMM_SUCCESS
    # Nothing answers a sync write; a read then gets its own reply, not a stale one.
    assert ph.readTxRx(sdk_port, 2, goal.address, goal.size)[0][:2] == [700 & 0xFF, 700 >> 8]
    assert sim.bus.servo(1).goal_ticks == 600
    assert sim.bus.stats().sync_writes == 1


def test_sdk_motion_reaches_goal(profile: ServoProfile, sim: ThreadedSimServoBus,
                                 sdk_port: sdk.PortHandler) -> None:
    ph = handler(profile)
    torque = profile.reg("torque_enable").address
    assert ph.write1ByteTxRx(sdk_port, 1, torque, 1) == (sdk.COMM_SUCCESS, 0)
    target = profile.center_tick + 40
    write = ph.write2ByteTxRx if profile.goal_position.size == 2 else ph.write4ByteTxRx
    assert write(sdk_port, 1, profile.goal_position.address, target) == (sdk.COMM_SUCCESS, 0)
    deadline = time.monotonic() + 2.0
    pos = 0
    while time.monotonic() < deadline:
        pos = ph.read2ByteTxRx(sdk_port, 1, profile.present_position.address)[0]
        if abs(pos - target) <= 1:
            break
        time.sleep(0.01)
    assert abs(pos - target) <= 1


def test_status_return_level_obeyed(profile: ServoProfile, sdk_port: sdk.PortHandler) -> None:
    ph = handler(profile)
    srl = profile.reg("status_return_level").address
    led = profile.reg("led").address
    assert ph.write1ByteTxRx(sdk_port, 1, srl, 1) == (sdk.COMM_SUCCESS, 0)
    # Level 1: writes are no longer answered, reads still are.
    assert ph.write1ByteTxRx(sdk_port, 1, led, 1)[0] == sdk.COMM_RX_TIMEOUT
    assert ph.read1ByteTxRx(sdk_port, 1, led) == (1, sdk.COMM_SUCCESS, 0)
    ph.write1ByteTxOnly(sdk_port, 1, srl, 0)
    # Level 0: only PING (the P1 SDK's ping also reads the model, so it fails there).
    assert ph.read1ByteTxRx(sdk_port, 1, led)[1] == sdk.COMM_RX_TIMEOUT
    if profile.protocol == 2:
        assert ph.ping(sdk_port, 1)[1] == sdk.COMM_SUCCESS


def test_reg_write_waits_for_action(profile: ServoProfile, sdk_port: sdk.PortHandler) -> None:
    ph = handler(profile)
    led = profile.reg("led").address
    assert ph.regWriteTxRx(sdk_port, 1, led, 1, [1]) == (sdk.COMM_SUCCESS, 0)
    assert ph.read1ByteTxRx(sdk_port, 1, led)[0] == 0
    ph.action(sdk_port, BROADCAST_ID)
    assert ph.read1ByteTxRx(sdk_port, 1, led)[0] == 1


# --- raw bytes -------------------------------------------------------------------------


def _open_at(path: str, baud: int) -> int:
    """A raw fd on the bus with the line speed set, as a serial tool would."""
    fd = os.open(path, os.O_RDWR | os.O_NOCTTY)
    attrs = termios.tcgetattr(fd)
    attrs[4] = attrs[5] = getattr(termios, f"B{baud}")
    termios.tcsetattr(fd, termios.TCSANOW, attrs)
    return fd


def _exchange(path: str, frame: bytes, baud: int, wait_s: float = 0.1) -> bytes:
    fd = _open_at(path, baud)
    try:
        os.write(fd, frame)
        out = b""
        while select.select([fd], [], [], wait_s)[0]:
            out += os.read(fd, 1024)
        return out
    finally:
        os.close(fd)


def test_never_answered_instructions_stay_silent(profile: ServoProfile,
                                                 sim: ThreadedSimServoBus) -> None:
    p = profile.protocol
    goal = profile.goal_position
    quiet = [
        Instruction(p, BROADCAST_ID, Inst.SYNC_WRITE, sync_write_params(
            p, goal.address, goal.size, {1: (600).to_bytes(goal.size, "little")})),
        Instruction(p, BROADCAST_ID, Inst.WRITE, write_params(p, profile.reg("led").address,
                                                              b"\x01")),
        Instruction(p, BROADCAST_ID, Inst.READ, read_params(p, 0, 2)),
        Instruction(p, BROADCAST_ID, Inst.ACTION),
    ]
    for pkt in quiet:
        assert _exchange(sim.bus.path, encode_instruction(pkt), profile.default_baud,
                         0.05) == b"", pkt


def test_return_delay_is_a_lower_bound(profile: ServoProfile, sim: ThreadedSimServoBus) -> None:
    sim.call(lambda: sim.bus.servo(1).write(profile.reg("return_delay_time").address,
                                            b"\xfe"))
    fd = _open_at(sim.bus.path, profile.default_baud)
    try:
        t0 = time.perf_counter()
        os.write(fd, encode_instruction(Instruction(profile.protocol, 1, Inst.PING)))
        assert select.select([fd], [], [], 1.0)[0]
        assert time.perf_counter() - t0 >= 254 * 2e-6
        os.read(fd, 64)
    finally:
        os.close(fd)


@pytest.mark.parametrize("profile", [AX12, MX64_P1])
def test_bulk_read_only_where_the_model_has_it(profile: ServoProfile,
                                               sim: ThreadedSimServoBus) -> None:
    frame = encode_instruction(Instruction(1, BROADCAST_ID, Inst.BULK_READ,
                                           bytes((0, 2, 1, 36, 2, 2, 36))))
    finder = PacketFinder(1, "status")
    got = finder.feed(_exchange(sim.bus.path, frame, profile.default_baud))
    if profile.has_bulk_read:
        center = profile.center_tick.to_bytes(2, "little")
        assert got == [Status(1, 1, 0, center), Status(1, 2, 0, center)]
    else:
        assert got == []


@pytest.mark.parametrize("profile", [AX12])
def test_goal_outside_angle_limits_is_refused(profile: ServoProfile,
                                              sim: ThreadedSimServoBus) -> None:
    sim.call(lambda: sim.bus.servo(1).write(8, (700).to_bytes(2, "little")))
    frame = encode_instruction(Instruction(1, 1, Inst.WRITE, write_params(
        1, 30, (800).to_bytes(2, "little"))))
    got = PacketFinder(1, "status").feed(_exchange(sim.bus.path, frame, profile.default_baud))
    assert got == [Status(1, 1, P1Error.ANGLE_LIMIT)]
    assert sim.bus.servo(1).goal_ticks == 512


@pytest.mark.parametrize("profile", [MX64_P2])
def test_p2_eeprom_locked_while_torque_on(profile: ServoProfile,
                                          sdk_port: sdk.PortHandler) -> None:
    ph = handler(profile)
    assert ph.write1ByteTxRx(sdk_port, 1, 64, 1) == (sdk.COMM_SUCCESS, 0)
    result, error = ph.write4ByteTxRx(sdk_port, 1, 48, 3000)
    assert result == sdk.COMM_SUCCESS and error == 0x07  # Access error
    found, result = ph.broadcastPing(sdk_port)
    assert result == sdk.COMM_SUCCESS and sorted(found) == [1, 2]


def test_junk_and_corruption_are_counted(profile: ServoProfile,
                                         sim: ThreadedSimServoBus) -> None:
    good = encode_instruction(Instruction(profile.protocol, 1, Inst.PING))
    bad = bytearray(good)
    bad[-1] ^= 0x55
    finder = PacketFinder(profile.protocol, "status")
    got = finder.feed(_exchange(sim.bus.path, b"\x00\x11junk" + bytes(bad) + good,
                                  profile.default_baud))
    assert len(got) == 1 and got[0].dxl_id == 1
    stats = sim.bus.stats()
    assert stats.bad_checksum == 1 and stats.junk_bytes >= 6


def test_answers_only_at_the_configured_baud(profile: ServoProfile, tmp_path: Path) -> None:
    wrong = 1_000_000 if profile.default_baud == 57600 else 57600
    ping = encode_instruction(Instruction(profile.protocol, 1, Inst.PING))
    with ThreadedSimServoBus(SimServoBus(profile, link=tmp_path / "ttyDXL")) as bus:
        assert _exchange(bus.path, ping, wrong) == b""
        deadline = time.monotonic() + 5.0
        while bus.wrong_baud_bytes < len(ping) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert bus.wrong_baud_bytes == len(ping)
        got = PacketFinder(profile.protocol, "status").feed(
            _exchange(bus.path, ping, profile.default_baud))
        assert [s.dxl_id for s in got] == [1]


def test_a_configured_baud_moves_the_bus(tmp_path: Path) -> None:
    ping = encode_instruction(Instruction(2, 1, Inst.PING))
    with ThreadedSimServoBus(SimServoBus(MX64_P2, link=tmp_path / "ttyDXL",
                                         baud_bps=1_000_000)) as bus:
        assert _exchange(bus.path, ping, 57600) == b""
        assert len(PacketFinder(2, "status").feed(_exchange(bus.path, ping, 1_000_000))) == 1


# --- faults ----------------------------------------------------------------------------


@pytest.mark.parametrize("profile", [MX64_P2])
def test_fault_hooks(profile: ServoProfile, sim: ThreadedSimServoBus,
                     sdk_port: sdk.PortHandler) -> None:
    ph = handler(profile)
    replies = sim.bus.stats().replies
    sim.bus.faults.reply_delay_s = 1.5  # beyond the reply window (34 ms + the extra)
    assert ph.ping(sdk_port, 1)[1] == sdk.COMM_RX_TIMEOUT
    sim.bus.faults.reply_delay_s = 0.0
    # Let the late reply arrive (the next transmit clears it), however late it comes.
    deadline = time.monotonic() + 10.0
    while sim.bus.stats().replies == replies and time.monotonic() < deadline:
        time.sleep(0.01)
    assert sim.bus.stats().replies == replies + 1
    sim.bus.faults.corrupt_tx = 1.0
    assert ph.ping(sdk_port, 1)[1] != sdk.COMM_SUCCESS
    sim.bus.faults.corrupt_tx = 0.0
    sim.bus.faults.drop_rx = 1.0
    assert ph.ping(sdk_port, 1)[1] == sdk.COMM_RX_TIMEOUT
    sim.bus.faults.drop_rx = 0.0
    assert ph.ping(sdk_port, 1)[1] == sdk.COMM_SUCCESS


@pytest.mark.parametrize("profile", [AX12])
def test_unplug_and_replug(profile: ServoProfile, sim: ThreadedSimServoBus,
                           sdk_port: sdk.PortHandler) -> None:
    ph = handler(profile)
    link = sim.bus.path
    sim.call(sim.bus.unplug)
    assert not os.path.exists(link)
    # The SDK's clearPort (tcflush) or write fails once the adapter is gone.
    with pytest.raises((OSError, termios.error)):
        ph.write1ByteTxOnly(sdk_port, 1, 25, 1)
    sim.call(sim.bus.replug)
    assert os.path.exists(link)
    # A fresh PortHandler: the old one is stuck "busy" after the exception.
    fresh = PatientPort(link)
    assert fresh.setBaudRate(profile.default_baud)
    assert ph.ping(fresh, 1)[0] == profile.model_number
    fresh.closePort()


# --- the motion model with injected time -----------------------------------------------


class Clock:
    def __init__(self) -> None:
        self.ns = 0

    def __call__(self) -> int:
        return self.ns


def test_motion_speed_limit_and_deadband() -> None:
    clock = Clock()
    servo = SimServo(AX12, 1, clock)
    servo.write(24, b"\x01")
    servo.write(32, (100).to_bytes(2, "little"))  # 11.1 rpm
    servo.write(30, (612).to_bytes(2, "little"))
    clock.ns = 100_000_000
    ticks_per_s = 100 * AX12.speed_unit_rad_s / AX12.rad_per_tick
    assert servo.present_ticks == round(512 + 0.1 * ticks_per_s)
    clock.ns = 2_000_000_000
    assert servo.present_ticks == 611  # stops inside the 1-tick compliance margin
    servo.write(30, (612).to_bytes(2, "little"))
    clock.ns = 3_000_000_000
    assert servo.present_ticks == 611


def test_motion_mx_full_speed_and_torque_off() -> None:
    clock = Clock()
    servo = SimServo(MX64_P2, 1, clock)
    servo.write(116, (3000).to_bytes(4, "little"))
    clock.ns = 10_000_000
    assert servo.present_ticks == 2048  # torque off: no motion
    servo.write(64, b"\x01")
    servo.write(116, (3000).to_bytes(4, "little"))
    clock.ns = 20_000_000
    step = MX64_P2.no_load_speed_rad_s * 0.01 / MX64_P2.rad_per_tick
    assert servo.present_ticks == round(2048 + step)
    servo.write(116, (2049).to_bytes(4, "little"))
    clock.ns = 1_000_000_000
    assert abs(servo.present_ticks - 2049) <= 1


def test_faults_are_seeded() -> None:
    a = Faults(drop_rx=0.5, seed=3).apply(bytes(range(64)), 0.5, 0.0)
    b = Faults(drop_rx=0.5, seed=3).apply(bytes(range(64)), 0.5, 0.0)
    assert a == b and 0 < len(a) < 64
    assert MX64_P1.rad_per_tick < AX12.rad_per_tick


@pytest.mark.parametrize("profile", [MX64_P2])
def test_p2_sync_read_and_reboot(profile: ServoProfile, sim: ThreadedSimServoBus,
                                 sdk_port: sdk.PortHandler) -> None:
    ph = handler(profile)
    group = sdk.GroupSyncRead(sdk_port, ph, 132, 4)
    assert group.addParam(1) and group.addParam(2)
    assert group.txRxPacket() == sdk.COMM_SUCCESS
    assert [group.getData(i, 132, 4) for i in (1, 2)] == [2048, 2048]
    assert ph.write1ByteTxRx(sdk_port, 1, 64, 1) == (sdk.COMM_SUCCESS, 0)
    assert ph.reboot(sdk_port, 1) == (sdk.COMM_SUCCESS, 0)
    assert not sim.bus.servo(1).torque_enabled
