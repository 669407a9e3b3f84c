"""MetaWear GATT protocol codec: command bytes out, notifications in. Pure, no I/O.

Every command is ``[module, register, payload...]`` written to the command
characteristic; every reply and every sensor sample arrives as a notification
``[module, register, payload...]`` on the notify characteristic. Bit 7 of the
register marks a one-shot read and its reply. Little-endian throughout. The byte
values follow the project's MetaWear protocol reference note
(``protocol-metawear.md``; section numbers below).

Quaternions go on the wire as (w, x, y, z) float32; this module converts them to the
project's (x, y, z, w) at the edge.
"""

from __future__ import annotations

import enum
import math
import struct
from dataclasses import dataclass
from typing import Final

from laserturret.errors import FramingError, ProtocolError

# --- GATT layout (section 1) ---------------------------------------------------------

METAWEAR_SERVICE: Final = "326a9000-85cb-9195-d9dd-464cfbbae75a"
COMMAND_CHAR: Final = "326a9001-85cb-9195-d9dd-464cfbbae75a"
NOTIFY_CHAR: Final = "326a9006-85cb-9195-d9dd-464cfbbae75a"
METABOOT_SERVICE: Final = "00001530-1212-efde-1523-785feabcd123"
DIS_SERVICE: Final = "0000180a-0000-1000-8000-00805f9b34fb"
DIS_MANUFACTURER_CHAR: Final = "00002a29-0000-1000-8000-00805f9b34fb"
DIS_MODEL_CHAR: Final = "00002a24-0000-1000-8000-00805f9b34fb"
DIS_SERIAL_CHAR: Final = "00002a25-0000-1000-8000-00805f9b34fb"
DIS_FIRMWARE_CHAR: Final = "00002a26-0000-1000-8000-00805f9b34fb"
DIS_HARDWARE_CHAR: Final = "00002a27-0000-1000-8000-00805f9b34fb"

MAX_PACKET_LEN: Final = 20
"""ATT MTU 23 minus 3: the board neither sends nor accepts longer packets."""

READ_BIT: Final = 0x80
"""Register bit that marks a one-shot read and its reply."""


class Module(enum.IntEnum):
    """MetaWear module ids (section 2.1), the ones this project uses."""

    SWITCH = 0x01
    LED = 0x02
    ACCELEROMETER = 0x03
    HAPTIC = 0x08
    DATA_PROCESSOR = 0x09
    EVENT = 0x0A
    LOGGING = 0x0B
    MACRO = 0x0F
    SETTINGS = 0x11
    GYRO = 0x13
    MAGNETOMETER = 0x15
    SENSOR_FUSION = 0x19
    DEBUG = 0xFE


class FusionMode(enum.IntEnum):
    """Bosch sensor-fusion modes (section 2.6); the algorithm runs at 100 Hz."""

    SLEEP = 0
    NDOF = 1
    IMU_PLUS = 2
    COMPASS = 3
    M4G = 4


class LedColor(enum.IntEnum):
    """LED channels (section 2.8)."""

    GREEN = 0
    RED = 1
    BLUE = 2


FUSION_RATE_HZ: Final = 100.0
"""The Bosch fusion library's fixed output rate."""

# Registers
_SWITCH_STATE = 0x01
_LED_PLAY = 0x01
_LED_STOP = 0x02
_LED_PATTERN = 0x03
_SENSOR_POWER = 0x01
_SENSOR_INTERRUPT = 0x02
_SENSOR_CONFIG = 0x03
_MAG_REPETITIONS = 0x04
_HAPTIC_PULSE = 0x01
_PROCESSOR_REMOVE_ALL = 0x08
_EVENT_ENTRY = 0x02
_EVENT_COMMAND = 0x03
_EVENT_REMOVE_ALL = 0x05
_SETTINGS_CONN_PARAMS = 0x09
_SETTINGS_DISCONNECT_EVENT = 0x0A
_SETTINGS_BATTERY = 0x0C
_FUSION_ENABLE = 0x01
_FUSION_MODE = 0x02
_FUSION_OUTPUT = 0x03
_FUSION_QUATERNION = 0x07
_DEBUG_RESET = 0x01
_DEBUG_DISCONNECT = 0x06
_INFO = 0x00
_NO_DATA_ID = 0xFF

FUSION_OUTPUT_QUATERNION: Final = 0x08
"""Output-enable mask bit 3."""
FUSION_OUTPUT_ALL: Final = 0x7F
"""Every output bit (0-6), used to clear the mask."""

# --- commands ------------------------------------------------------------------------


def _cmd(module: int, register: int, *payload: int) -> bytes:
    return bytes((module, register, *payload))


def module_info_read(module: int) -> bytes:
    """Module discovery (section 2.2): the board answers ``[id, 0x80, impl, rev, ...]``."""
    return _cmd(module, _INFO | READ_BIT)


# Accelerometer BMI160 (section 2.3), gyro BMI160 (2.4), magnetometer BMM150 (2.5)

_BMI160_ACC_RANGE: Final = {2: 0x03, 4: 0x05, 8: 0x08, 16: 0x0C}
_BMI160_GYRO_RANGE: Final = {2000: 0, 1000: 1, 500: 2, 250: 3, 125: 4}
_BMI160_CONF_100HZ: Final = 0x28
"""odr code 8 (100 Hz) with normal bandwidth: the rate fusion needs (section 2.3)."""
_FUSION_ACC_RANGE: Final = {2: 0, 4: 1, 8: 2, 16: 3}
_FUSION_GYRO_RANGE: Final = {2000: 0, 1000: 1, 500: 2, 250: 3}
_MAG_ODR_25HZ: Final = 6
_MAG_XY_REPS: Final = 9
_MAG_Z_REPS: Final = 15


def acc_config_bmi160(range_g: int) -> bytes:
    """Accelerometer at 100 Hz with the given range (2, 4, 8 or 16 g)."""
    return _cmd(
        Module.ACCELEROMETER, _SENSOR_CONFIG, _BMI160_CONF_100HZ, _BMI160_ACC_RANGE[range_g]
    )


def gyro_config_bmi160(range_dps: int) -> bytes:
    """Gyroscope at 100 Hz with the given range (125 ... 2000 deg/s)."""
    return _cmd(Module.GYRO, _SENSOR_CONFIG, _BMI160_CONF_100HZ, _BMI160_GYRO_RANGE[range_dps])


def mag_repetitions_fusion() -> bytes:
    """Magnetometer repetitions of the fusion preset (xy 9, z 15)."""
    return _cmd(Module.MAGNETOMETER, _MAG_REPETITIONS, (_MAG_XY_REPS - 1) // 2, _MAG_Z_REPS - 1)


def mag_rate_fusion() -> bytes:
    """Magnetometer at 25 Hz, the rate fusion always uses."""
    return _cmd(Module.MAGNETOMETER, _SENSOR_CONFIG, _MAG_ODR_25HZ)


def sensor_interrupt(module: int, enable: bool) -> bytes:
    """Data interrupt of acc, gyro or mag: ``(enable mask, disable mask)``."""
    return _cmd(module, _SENSOR_INTERRUPT, *((1, 0) if enable else (0, 1)))


def sensor_power(module: int, start: bool) -> bytes:
    """Start or stop acc, gyro or mag."""
    return _cmd(module, _SENSOR_POWER, 1 if start else 0)


# Sensor fusion (section 2.6)


def fusion_mode(mode: FusionMode, acc_range_g: int, gyro_range_dps: int) -> bytes:
    """Fusion mode and ranges: ranges byte = ``acc | (gyro + 1) << 4``."""
    ranges = _FUSION_ACC_RANGE[acc_range_g] | ((_FUSION_GYRO_RANGE[gyro_range_dps] + 1) << 4)
    return _cmd(Module.SENSOR_FUSION, _FUSION_MODE, int(mode), ranges)


def fusion_output(enable_mask: int, disable_mask: int) -> bytes:
    """Fusion output-enable register ``(enable mask, disable mask)``."""
    return _cmd(Module.SENSOR_FUSION, _FUSION_OUTPUT, enable_mask, disable_mask)


def fusion_enable(run: bool) -> bytes:
    """Start (True) or stop fusion; writing it resets the filter."""
    return _cmd(Module.SENSOR_FUSION, _FUSION_ENABLE, 1 if run else 0)


def quaternion_subscribe(on: bool) -> bytes:
    """Turn the quaternion register's notifications on or off."""
    return _cmd(Module.SENSOR_FUSION, _FUSION_QUATERNION, 1 if on else 0)


# Switch (2.7), LED (2.8), haptic (2.9)


def switch_subscribe(on: bool) -> bytes:
    """Turn button notifications on or off."""
    return _cmd(Module.SWITCH, _SWITCH_STATE, 1 if on else 0)


LED_REPEAT_FOREVER: Final = 0xFF
_LED_MODE_FLASH: Final = 0x02
_LED_MAX_INTENSITY: Final = 31


@dataclass(frozen=True, slots=True)
class LedPatternSpec:
    """One LED channel's flash pattern (section 2.8). Times in ms, intensity 0-31."""

    high_intensity: int
    low_intensity: int
    rise_ms: int
    high_ms: int
    fall_ms: int
    period_ms: int
    delay_ms: int
    repeat: int


def led_pattern(color: LedColor, spec: LedPatternSpec) -> bytes:
    """The 17-byte pattern write for one channel."""
    if not (0 <= spec.low_intensity <= spec.high_intensity <= _LED_MAX_INTENSITY):
        raise ValueError(f"LED intensities must satisfy 0 <= low <= high <= 31: {spec}")
    if not 1 <= spec.repeat <= LED_REPEAT_FOREVER:
        raise ValueError(f"LED repeat count must be 1..255 (0 is undefined): {spec.repeat}")
    return _cmd(Module.LED, _LED_PATTERN, int(color), _LED_MODE_FLASH) + struct.pack(
        "<BBHHHHHB",
        spec.high_intensity,
        spec.low_intensity,
        spec.rise_ms,
        spec.high_ms,
        spec.fall_ms,
        spec.period_ms,
        spec.delay_ms,
        spec.repeat,
    )


def led_play() -> bytes:
    """Play the written patterns."""
    return _cmd(Module.LED, _LED_PLAY, 1)


def led_stop(clear: bool) -> bytes:
    """Stop the LED; with ``clear`` also forget every channel's pattern."""
    return _cmd(Module.LED, _LED_STOP, 1 if clear else 0)


_HAPTIC_MAX_DUTY: Final = 248
_HAPTIC_MODE_MOTOR: Final = 0


def haptic_motor(strength_pct: float, width_ms: int) -> bytes:
    """One vibration-motor pulse; duty byte = floor(pct / 100 * 248)."""
    if not 0.0 <= strength_pct <= 100.0:
        raise ValueError(f"haptic strength must be 0..100 %: {strength_pct}")
    if not 0 <= width_ms <= 0xFFFF:
        raise ValueError(f"haptic pulse width must be 0..65535 ms: {width_ms}")
    duty = math.floor(strength_pct / 100.0 * _HAPTIC_MAX_DUTY)
    return _cmd(Module.HAPTIC, _HAPTIC_PULSE, duty) + struct.pack(
        "<HB", width_ms, _HAPTIC_MODE_MOTOR
    )


# Settings (2.10)

_CONN_INTERVAL_UNIT_MS: Final = 1.25
_SUPERVISION_UNIT_MS: Final = 10.0


def connection_parameters(
    min_interval_ms: float, max_interval_ms: float, latency: int, timeout_ms: float
) -> bytes:
    """Ask the board to request these BLE connection parameters from the central."""
    return _cmd(Module.SETTINGS, _SETTINGS_CONN_PARAMS) + struct.pack(
        "<HHHH",
        round(min_interval_ms / _CONN_INTERVAL_UNIT_MS),
        round(max_interval_ms / _CONN_INTERVAL_UNIT_MS),
        latency,
        round(timeout_ms / _SUPERVISION_UNIT_MS),
    )


def battery_read() -> bytes:
    """Read charge and voltage (settings rev >= 3)."""
    return _cmd(Module.SETTINGS, _SETTINGS_BATTERY | READ_BIT)


# Data processor, events (2.12), debug (2.11)


def processors_remove_all() -> bytes:
    """Delete every data processor."""
    return _cmd(Module.DATA_PROCESSOR, _PROCESSOR_REMOVE_ALL)


def events_remove_all() -> bytes:
    """Delete every recorded event command."""
    return _cmd(Module.EVENT, _EVENT_REMOVE_ALL)


DISCONNECT_EVENT: Final = (int(Module.SETTINGS), _SETTINGS_DISCONNECT_EVENT, _NO_DATA_ID)
"""Event source that fires when the board loses the link (settings rev >= 2)."""


def event_record(source: tuple[int, int, int], command: bytes) -> tuple[bytes, bytes]:
    """The two writes that make the board run ``command`` when ``source`` fires.

    Returns (entry, parameters); the board answers the second with ``0a 02 <id>``.
    """
    if len(command) < 2 or len(command) - 2 > MAX_PACKET_LEN - 2:
        raise ValueError(f"event command must be 2..20 bytes: {command.hex(' ')}")
    params = command[2:]
    entry = _cmd(Module.EVENT, _EVENT_ENTRY, *source, command[0], command[1], len(params))
    return entry, _cmd(Module.EVENT, _EVENT_COMMAND) + params


def debug_disconnect() -> bytes:
    """Ask the board to drop the link (the vendor's clean way out)."""
    return _cmd(Module.DEBUG, _DEBUG_DISCONNECT)


def debug_reset() -> bytes:
    """Soft reset: all volatile state goes, the link drops."""
    return _cmd(Module.DEBUG, _DEBUG_RESET)


# --- notifications -------------------------------------------------------------------


class MalformedNotificationError(FramingError):
    """A notification has a known header but an impossible length or value."""


class UnknownNotificationError(ProtocolError):
    """A notification from a register this client never asked for."""


@dataclass(frozen=True, slots=True)
class QuaternionData:
    """Fusion quaternion, converted to (x, y, z, w)."""

    x: float
    y: float
    z: float
    w: float


@dataclass(frozen=True, slots=True)
class SwitchData:
    """Button state: pressed (True) or released."""

    pressed: bool


@dataclass(frozen=True, slots=True)
class BatteryData:
    """Battery reply: charge in percent and voltage in millivolts."""

    charge_pct: int
    voltage_mv: int


@dataclass(frozen=True, slots=True)
class ModuleInfo:
    """Discovery reply; an absent module has ``present`` False and zero fields."""

    module: int
    present: bool
    implementation: int
    revision: int
    extra: bytes


@dataclass(frozen=True, slots=True)
class EventRecorded:
    """The board stored an event command under ``event_id``."""

    event_id: int


Notification = QuaternionData | SwitchData | BatteryData | ModuleInfo | EventRecorded

_QUAT_LEN: Final = 18
_SWITCH_LEN: Final = 3
_BATTERY_LEN: Final = 5
_EVENT_ID_LEN: Final = 3
_QUAT_NORM_MIN: Final = 0.5
"""Below this the sample is uninitialised or corrupt (zeros before the filter runs)."""
_QUAT_NORM_MAX: Final = 1.5
"""Float32 unit quaternions are within 1e-6 of 1; far above means corruption."""
_QUAT = struct.Struct("<4f")
_BATTERY = struct.Struct("<BH")

QUATERNION_HEADER: Final = bytes((Module.SENSOR_FUSION, _FUSION_QUATERNION))
SWITCH_HEADER: Final = bytes((Module.SWITCH, _SWITCH_STATE))
BATTERY_HEADER: Final = bytes((Module.SETTINGS, _SETTINGS_BATTERY | READ_BIT))
EVENT_ID_HEADER: Final = bytes((Module.EVENT, _EVENT_ENTRY))


def module_info_header(module: int) -> bytes:
    """The header of the discovery reply for ``module``."""
    return bytes((module, _INFO | READ_BIT))


def _expect_len(data: bytes, n: int, what: str) -> None:
    if len(data) != n:
        raise MalformedNotificationError(
            f"{what}: {len(data)} bytes, expected {n}: {data.hex(' ')}"
        )


def decode_notification(data: bytes) -> Notification:
    """Decode one notification.

    Raises:
        MalformedNotificationError: known header, wrong length or impossible value.
        UnknownNotificationError: a register this codec does not decode.
    """
    if len(data) < 2:
        raise MalformedNotificationError(f"notification shorter than a header: {data.hex(' ')}")
    if len(data) > MAX_PACKET_LEN:
        raise MalformedNotificationError(f"notification longer than 20 bytes: {len(data)}")
    module, register = data[0], data[1]
    header = data[:2]
    if header == QUATERNION_HEADER:
        _expect_len(data, _QUAT_LEN, "quaternion")
        w, x, y, z = _QUAT.unpack_from(data, 2)
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        if not _QUAT_NORM_MIN <= norm <= _QUAT_NORM_MAX:  # also rejects NaN
            raise MalformedNotificationError(f"quaternion norm {norm:.3g}: {data.hex(' ')}")
        return QuaternionData(x, y, z, w)
    if header == SWITCH_HEADER:
        _expect_len(data, _SWITCH_LEN, "switch")
        if data[2] > 1:
            raise MalformedNotificationError(f"switch state {data[2]}: {data.hex(' ')}")
        return SwitchData(pressed=data[2] == 1)
    if header == BATTERY_HEADER:
        _expect_len(data, _BATTERY_LEN, "battery")
        pct, mv = _BATTERY.unpack_from(data, 2)
        if pct > 100:
            raise MalformedNotificationError(f"battery charge {pct} %: {data.hex(' ')}")
        return BatteryData(charge_pct=pct, voltage_mv=mv)
    if header == EVENT_ID_HEADER:
        _expect_len(data, _EVENT_ID_LEN, "event id")
        return EventRecorded(event_id=data[2])
    if register == _INFO | READ_BIT:
        if len(data) == 2:
            return ModuleInfo(module, present=False, implementation=0, revision=0, extra=b"")
        if len(data) == 3:
            raise MalformedNotificationError(f"module info without revision: {data.hex(' ')}")
        return ModuleInfo(module, True, data[2], data[3], bytes(data[4:]))
    raise UnknownNotificationError(f"register {module:02x} {register:02x}: {data.hex(' ')}")


# --- board side: the notifications the emulator (and the tests) build ---------------


def encode_quaternion(x: float, y: float, z: float, w: float) -> bytes:
    """The quaternion notification for (x, y, z, w); the wire order is w, x, y, z."""
    return QUATERNION_HEADER + _QUAT.pack(w, x, y, z)


def encode_switch(pressed: bool) -> bytes:
    """The button notification."""
    return SWITCH_HEADER + bytes((1 if pressed else 0,))


def encode_battery(charge_pct: int, voltage_mv: int) -> bytes:
    """The battery reply."""
    return BATTERY_HEADER + _BATTERY.pack(charge_pct, voltage_mv)


def encode_module_info(module: int, info: bytes | None) -> bytes:
    """The discovery reply: ``info`` = implementation, revision, extra; None = absent."""
    return module_info_header(module) + (info or b"")


def encode_event_recorded(event_id: int) -> bytes:
    """The reply to an event command write."""
    return EVENT_ID_HEADER + bytes((event_id,))
