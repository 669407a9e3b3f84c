"""MetaWear codec: every command against the reference bytes, notifications, malformed input."""

from __future__ import annotations

import contextlib
import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from laserturret.devices.metawear import codec
from laserturret.devices.metawear.codec import (
    BatteryData,
    EventRecorded,
    FusionMode,
    LedColor,
    LedPatternSpec,
    MalformedNotificationError,
    Module,
    ModuleInfo,
    QuaternionData,
    SwitchData,
    UnknownNotificationError,
)
from laserturret.errors import ProtocolError


def h(text: str) -> bytes:
    return bytes.fromhex(text)


# --- commands: reference section in the comment of each row -------------------------

COMMAND_VECTORS = [
    # 2.10 settings
    (codec.connection_parameters(7.5, 7.5, 0, 6000), "11 09 06 00 06 00 00 00 58 02"),
    (codec.connection_parameters(7.5, 10.0, 0, 3000), "11 09 06 00 08 00 00 00 2c 01"),
    (codec.battery_read(), "11 8c"),
    # 2.6 fusion: mode and ranges
    (codec.fusion_mode(FusionMode.NDOF, 16, 2000), "19 02 01 13"),
    (codec.fusion_mode(FusionMode.NDOF, 8, 2000), "19 02 01 12"),
    (codec.fusion_mode(FusionMode.NDOF, 2, 2000), "19 02 01 10"),
    (codec.fusion_mode(FusionMode.IMU_PLUS, 16, 2000), "19 02 02 13"),
    # 2.3 / 2.4 / 2.5 sensors in the NDoF sequence
    (codec.acc_config_bmi160(16), "03 03 28 0c"),
    (codec.acc_config_bmi160(2), "03 03 28 03"),
    (codec.gyro_config_bmi160(2000), "13 03 28 00"),
    (codec.gyro_config_bmi160(250), "13 03 28 03"),
    (codec.sensor_power(Module.MAGNETOMETER, False), "15 01 00"),
    (codec.mag_repetitions_fusion(), "15 04 04 0e"),
    (codec.mag_rate_fusion(), "15 03 06"),
    (codec.quaternion_subscribe(True), "19 07 01"),
    (codec.quaternion_subscribe(False), "19 07 00"),
    (codec.sensor_interrupt(Module.ACCELEROMETER, True), "03 02 01 00"),
    (codec.sensor_interrupt(Module.GYRO, True), "13 02 01 00"),
    (codec.sensor_interrupt(Module.MAGNETOMETER, True), "15 02 01 00"),
    (codec.sensor_interrupt(Module.ACCELEROMETER, False), "03 02 00 01"),
    (codec.sensor_interrupt(Module.GYRO, False), "13 02 00 01"),
    (codec.sensor_interrupt(Module.MAGNETOMETER, False), "15 02 00 01"),
    (codec.sensor_power(Module.ACCELEROMETER, True), "03 01 01"),
    (codec.sensor_power(Module.GYRO, True), "13 01 01"),
    (codec.sensor_power(Module.MAGNETOMETER, True), "15 01 01"),
    (codec.sensor_power(Module.ACCELEROMETER, False), "03 01 00"),
    (codec.sensor_power(Module.GYRO, False), "13 01 00"),
    (codec.fusion_output(codec.FUSION_OUTPUT_QUATERNION, 0), "19 03 08 00"),
    (codec.fusion_output(0, codec.FUSION_OUTPUT_ALL), "19 03 00 7f"),
    (codec.fusion_enable(True), "19 01 01"),
    (codec.fusion_enable(False), "19 01 00"),
    # 2.7 switch
    (codec.switch_subscribe(True), "01 01 01"),
    (codec.switch_subscribe(False), "01 01 00"),
    # 2.8 LED: solid red forever, controls
    (
        codec.led_pattern(LedColor.RED, LedPatternSpec(31, 31, 0, 500, 0, 1000, 0, 0xFF)),
        "02 03 01 02 1f 1f 00 00 f4 01 00 00 e8 03 00 00 ff",
    ),
    (codec.led_play(), "02 01 01"),
    (codec.led_stop(clear=False), "02 02 00"),
    (codec.led_stop(clear=True), "02 02 01"),
    # 2.9 haptic
    (codec.haptic_motor(100.0, 200), "08 01 f8 c8 00 00"),
    (codec.haptic_motor(50.0, 80), "08 01 7c 50 00 00"),
    # 2.12 / 2.11 teardown
    (codec.processors_remove_all(), "09 08"),
    (codec.events_remove_all(), "0a 05"),
    (codec.debug_disconnect(), "fe 06"),
    (codec.debug_reset(), "fe 01"),
    # 2.2 discovery
    (codec.module_info_read(Module.SENSOR_FUSION), "19 80"),
    (codec.module_info_read(Module.SETTINGS), "11 80"),
]


@pytest.mark.parametrize(("command", "expected"), COMMAND_VECTORS)
def test_command_bytes_match_reference(command: bytes, expected: str) -> None:
    assert command == h(expected)
    assert len(command) <= codec.MAX_PACKET_LEN


def test_event_record_matches_sdk_vector() -> None:
    # The SDK test: haptic 100 % for 3 s on disconnect.
    entry, params = codec.event_record(codec.DISCONNECT_EVENT, codec.haptic_motor(100.0, 3000))
    assert entry == h("0a 02 11 0a ff 08 01 04")
    assert params == h("0a 03 f8 b8 0b 00")


def test_event_record_without_parameters() -> None:
    entry, params = codec.event_record(codec.DISCONNECT_EVENT, codec.processors_remove_all())
    assert entry == h("0a 02 11 0a ff 09 08 00")
    assert params == h("0a 03")


def test_event_record_refuses_a_header_only_fragment() -> None:
    with pytest.raises(ValueError, match=r"2\.\.20 bytes"):
        codec.event_record(codec.DISCONNECT_EVENT, b"\x19")


@pytest.mark.parametrize(
    "spec",
    [
        LedPatternSpec(32, 0, 0, 50, 0, 500, 0, 1),
        LedPatternSpec(10, 20, 0, 50, 0, 500, 0, 1),
        LedPatternSpec(31, 0, 0, 50, 0, 500, 0, 0),
    ],
)
def test_led_pattern_rejects_impossible_values(spec: LedPatternSpec) -> None:
    with pytest.raises(ValueError, match="LED"):
        codec.led_pattern(LedColor.GREEN, spec)


@pytest.mark.parametrize(("pct", "width"), [(-1.0, 10), (101.0, 10), (50.0, 70000)])
def test_haptic_rejects_out_of_range(pct: float, width: int) -> None:
    with pytest.raises(ValueError, match="haptic"):
        codec.haptic_motor(pct, width)


# --- notifications -------------------------------------------------------------------

QUAT_VECTOR = h("19 07 1b 9b 70 3f 8c 5e 4d bd 07 7f 1d be 78 02 9a be")


def test_quaternion_vector_decodes_to_xyzw() -> None:
    q = codec.decode_notification(QUAT_VECTOR)
    assert isinstance(q, QuaternionData)
    assert (q.x, q.y, q.z, q.w) == pytest.approx((-0.0501, -0.1538, -0.3008, 0.9399), abs=1e-4)


def test_battery_vector() -> None:
    assert codec.decode_notification(h("11 8c 63 34 10")) == BatteryData(99, 4148)


def test_switch_press_and_release() -> None:
    assert codec.decode_notification(h("01 01 01")) == SwitchData(pressed=True)
    assert codec.decode_notification(h("01 01 00")) == SwitchData(pressed=False)


def test_module_info_present_and_absent() -> None:
    info = codec.decode_notification(h("19 80 00 00 03 00 06 00 02 00 01 00"))
    assert info == ModuleInfo(0x19, True, 0, 0, h("03 00 06 00 02 00 01 00"))
    assert codec.decode_notification(h("10 80")) == ModuleInfo(0x10, False, 0, 0, b"")


def test_event_id_reply() -> None:
    assert codec.decode_notification(h("0a 02 05")) == EventRecorded(5)


def test_unknown_register_is_its_own_error() -> None:
    euler = h("19 08 b1 f9 c5 41 44 b9 f1 c2 1a 2f 04 c2 b1 f9 c5 41")
    with pytest.raises(UnknownNotificationError):
        codec.decode_notification(euler)


@pytest.mark.parametrize(
    "data",
    [
        "",
        "19",
        "19 07 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00",  # all-zero: uninitialised
        "19 07" + " 00 00 c0 7f" * 4,  # NaN
        "19 07" + " 00 00 00 40" * 4,  # norm 4
        "01 01 02",
        "01 01",
        "11 8c 65 34 10",  # 101 %
        "11 8c 63 34",
        "0a 02",
        "19 80 00",
        "19 07" + " 00" * 19,  # 21 bytes: longer than any BLE notification
    ],
)
def test_malformed_notifications_are_rejected(data: str) -> None:
    with pytest.raises(MalformedNotificationError):
        codec.decode_notification(h(data))


VALID = [QUAT_VECTOR, h("11 8c 63 34 10"), h("01 01 01"), h("0a 02 05")]


@pytest.mark.parametrize("valid", VALID)
def test_every_truncation_and_extension_is_rejected(valid: bytes) -> None:
    for n in range(len(valid)):
        with pytest.raises(ProtocolError):
            codec.decode_notification(valid[:n])
    with pytest.raises(MalformedNotificationError):
        codec.decode_notification(valid + b"\x00")


unit_quats = st.tuples(*[st.floats(-1.0, 1.0)] * 4).filter(
    lambda q: sum(c * c for c in q) > 0.01
).map(lambda q: tuple(c / math.sqrt(sum(x * x for x in q)) for c in q))


@settings(max_examples=200)
@given(unit_quats)
def test_quaternion_round_trip(q: tuple[float, float, float, float]) -> None:
    data = codec.encode_quaternion(*q)
    assert len(data) == 18
    assert struct.unpack_from("<f", data, 2)[0] == pytest.approx(q[3], abs=1e-6)  # w first
    d = codec.decode_notification(data)
    assert isinstance(d, QuaternionData)
    assert (d.x, d.y, d.z, d.w) == pytest.approx(q, abs=1e-6)


@settings(max_examples=300)
@given(st.binary(max_size=24))
def test_arbitrary_bytes_decode_or_raise_protocol_error(data: bytes) -> None:
    with contextlib.suppress(ProtocolError):
        codec.decode_notification(data)


@settings(max_examples=200)
@given(st.integers(0, 17), st.integers(1, 255))
def test_corrupting_a_quaternion_byte_never_crashes(index: int, xor: int) -> None:
    data = bytearray(QUAT_VECTOR)
    data[index] ^= xor
    try:
        d = codec.decode_notification(bytes(data))
    except ProtocolError:
        return
    # A payload flip may still give a plausible quaternion (BLE has its own CRC);
    # a header flip must never be read as one.
    assert isinstance(d, QuaternionData) == (index >= 2)


@settings(max_examples=100)
@given(st.booleans(), st.integers(0, 100), st.integers(0, 0xFFFF), st.integers(0, 255))
def test_board_side_encoders_round_trip(pressed: bool, pct: int, mv: int, eid: int) -> None:
    assert codec.decode_notification(codec.encode_switch(pressed)) == SwitchData(pressed)
    assert codec.decode_notification(codec.encode_battery(pct, mv)) == BatteryData(pct, mv)
    assert codec.decode_notification(codec.encode_event_recorded(eid)) == EventRecorded(eid)
