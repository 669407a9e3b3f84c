"""Servo model profiles: control tables, resolution, ranges, speeds, baud rates.

Three models (reference sections 7.2 and 8.2):

* ``ax12``: AX-12A / AX-12+, Protocol 1.0, model number 12, 1024 ticks over 300 deg;
* ``mx64-p1``: MX-64 with the 1.0 firmware, Protocol 1.0, model number 310, 4096 ticks
  over 360 deg, the AX layout up to address 49 (PID gains where AX has compliance);
* ``mx64-p2``: MX-64 with the 2.0 firmware, Protocol 2.0, model number 311, goal position
  at 116 (4 bytes), Operating Mode at 11;
* ``mx64-p2-p1``: the same servo set to speak Protocol 1.0 framing (Protocol Type 1) with
  the 2.0 table, model number 311.

``protocol`` is the framing, ``table`` the control-table generation (1: AX / MX 1.0
layout, 2: the 2.0 firmware's).

The simulator builds its control table from :attr:`ServoProfile.registers`; the driver
uses the role fields (``goal_position``, ``speed_limit``...) so one driver serves all.
Positions are servo ticks: tick 0 is one end of the range, ``center_tick`` its middle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from laserturret.errors import ConfigError

RPM_TO_RAD_S = 2.0 * math.pi / 60.0


@dataclass(frozen=True, slots=True)
class Register:
    """One control-table entry; ``minimum``/``maximum`` bound writes (raw units)."""

    name: str
    address: int
    size: int
    default: int = 0
    minimum: int = 0
    maximum: int = 0
    writable: bool = True
    eeprom: bool = False
    signed: bool = False

    @property
    def end(self) -> int:
        """First address after this register."""
        return self.address + self.size


def _ro(name: str, address: int, size: int, default: int = 0, signed: bool = False) -> Register:
    return Register(name, address, size, default, writable=False, signed=signed)


def _ee(name: str, address: int, size: int, default: int, lo: int, hi: int,
        signed: bool = False) -> Register:
    return Register(name, address, size, default, lo, hi, eeprom=True, signed=signed)


def _rw(name: str, address: int, size: int, default: int, lo: int, hi: int,
        signed: bool = False) -> Register:
    return Register(name, address, size, default, lo, hi, signed=signed)


@dataclass(frozen=True, slots=True)
class ServoProfile:
    """Everything the driver and the simulator need to know about one servo model."""

    key: str
    title: str
    model_number: int
    protocol: int
    table: int
    firmware_version: int
    ticks: int
    range_rad: float
    center_tick: int
    default_baud: int
    no_load_speed_rad_s: float
    speed_unit_rad_s: float
    registers: tuple[Register, ...]
    gains: tuple[str, ...]
    has_bulk_read: bool
    _by_name: dict[str, Register] = field(init=False, repr=False, compare=False, hash=False)

    def __post_init__(self) -> None:
        # The simulator looks registers up on every read and write (tens of thousands a
        # minute): an index instead of a scan of the table.
        object.__setattr__(self, "_by_name", {r.name: r for r in self.registers})

    @property
    def rad_per_tick(self) -> float:
        """Angle of one position step."""
        return self.range_rad / self.ticks

    @property
    def table_size(self) -> int:
        """Bytes of control table the simulator holds."""
        return max(r.end for r in self.registers)

    def reg(self, name: str) -> Register:
        """The register called ``name``; KeyError names the model if it has none."""
        try:
            return self._by_name[name]
        except KeyError:
            raise KeyError(f"{self.title} has no register {name!r}") from None

    def has(self, name: str) -> bool:
        """Whether the model has a register called ``name``."""
        return name in self._by_name

    # Role registers: the same job under different names/addresses per model.
    @property
    def goal_position(self) -> Register:
        """Where the servo goes (ticks)."""
        return self.reg("goal_position")

    @property
    def present_position(self) -> Register:
        """Where the servo is (ticks)."""
        return self.reg("present_position")

    @property
    def speed_limit(self) -> Register:
        """Joint speed cap: Moving Speed (1.0 table) or Profile Velocity (2.0); 0 = none."""
        return self.reg("profile_velocity" if self.table == 2 else "moving_speed")

    @property
    def min_limit(self) -> Register:
        """Lower joint limit (ticks): CW Angle Limit (1.0) or Min Position Limit (2.0)."""
        return self.reg("min_position_limit" if self.table == 2 else "cw_angle_limit")

    @property
    def max_limit(self) -> Register:
        """Upper joint limit (ticks): CCW Angle Limit (1.0) or Max Position Limit (2.0)."""
        return self.reg("max_position_limit" if self.table == 2 else "ccw_angle_limit")

    @property
    def present_load(self) -> Register:
        """Present Load (1.0: 0.1 %, bit 10 = CW) or Present Current (2.0, signed)."""
        return self.reg("present_current" if self.table == 2 else "present_load")

    @property
    def present_voltage(self) -> Register:
        """Supply voltage, 0.1 V units."""
        return self.reg("present_input_voltage" if self.table == 2 else "present_voltage")

    @property
    def health_block(self) -> tuple[int, int]:
        """(address, length) of one READ covering position, load, voltage, temperature."""
        regs = (self.present_position, self.present_load, self.present_voltage,
                self.reg("present_temperature"))
        start = min(r.address for r in regs)
        return start, max(r.end for r in regs) - start

    def baud_bps(self, register_value: int) -> int:
        """Bit rate selected by a Baud Rate register value."""
        if self.table == 2:
            table = {0: 9600, 1: 57600, 2: 115200, 3: 1_000_000, 4: 2_000_000,
                     5: 3_000_000, 6: 4_000_000, 7: 4_500_000}
            return table.get(register_value, 57600)
        if self.key == "mx64-p1" and register_value in (250, 251, 252):
            return {250: 2_250_000, 251: 2_500_000, 252: 3_000_000}[register_value]
        return 2_000_000 // (register_value + 1)

    def baud_register(self, bps: int) -> int:
        """The Baud Rate register value for ``bps`` (within 3 %, as the servos tolerate).

        Raises:
            ConfigError: the model cannot run at that rate.
        """
        limit = {"ax12": 1_000_000}.get(self.key, 4_500_000 if self.table == 2 else 3_000_000)
        candidates = [v for v in (range(8) if self.table == 2 else range(255))
                      if self.baud_bps(v) <= limit]
        best = min(candidates, key=lambda v: abs(self.baud_bps(v) - bps))
        if abs(self.baud_bps(best) - bps) > 0.03 * bps:
            raise ConfigError(f"{self.title} cannot run at {bps} bit/s")
        return best


_P1_COMMON_HEAD = (
    _ro("model_number", 0, 2),
    _ro("firmware_version", 2, 1),
    _ee("id", 3, 1, 1, 0, 253),
    _ee("return_delay_time", 5, 1, 250, 0, 254),
)

_AX12_REGISTERS = (
    *_P1_COMMON_HEAD,
    _ee("baud_rate", 4, 1, 1, 0, 254),
    _ee("cw_angle_limit", 6, 2, 0, 0, 1023),
    _ee("ccw_angle_limit", 8, 2, 1023, 0, 1023),
    _ee("temperature_limit", 11, 1, 70, 0, 150),
    _ee("min_voltage_limit", 12, 1, 60, 50, 250),
    _ee("max_voltage_limit", 13, 1, 140, 50, 250),
    _ee("max_torque", 14, 2, 1023, 0, 1023),
    _ee("status_return_level", 16, 1, 2, 0, 2),
    _ee("alarm_led", 17, 1, 36, 0, 127),
    _ee("shutdown", 18, 1, 36, 0, 127),
    _rw("torque_enable", 24, 1, 0, 0, 1),
    _rw("led", 25, 1, 0, 0, 1),
    _rw("cw_compliance_margin", 26, 1, 1, 0, 255),
    _rw("ccw_compliance_margin", 27, 1, 1, 0, 255),
    _rw("cw_compliance_slope", 28, 1, 32, 0, 254),
    _rw("ccw_compliance_slope", 29, 1, 32, 0, 254),
    _rw("goal_position", 30, 2, 512, 0, 1023),
    _rw("moving_speed", 32, 2, 0, 0, 1023),
    _rw("torque_limit", 34, 2, 1023, 0, 1023),
    _ro("present_position", 36, 2, 512),
    _ro("present_speed", 38, 2),
    _ro("present_load", 40, 2),
    _ro("present_voltage", 42, 1, 120),
    _ro("present_temperature", 43, 1, 32),
    _ro("registered", 44, 1),
    _ro("moving", 46, 1),
    _rw("lock", 47, 1, 0, 0, 1),
    _rw("punch", 48, 2, 32, 0, 1023),
)

_MX64_P1_REGISTERS = (
    *_P1_COMMON_HEAD,
    _ee("baud_rate", 4, 1, 34, 0, 254),
    _ee("cw_angle_limit", 6, 2, 0, 0, 4095),
    _ee("ccw_angle_limit", 8, 2, 4095, 0, 4095),
    _ee("temperature_limit", 11, 1, 80, 0, 150),
    _ee("min_voltage_limit", 12, 1, 60, 50, 250),
    _ee("max_voltage_limit", 13, 1, 240, 50, 250),
    _ee("max_torque", 14, 2, 1023, 0, 1023),
    _ee("status_return_level", 16, 1, 2, 0, 2),
    _ee("alarm_led", 17, 1, 36, 0, 127),
    _ee("shutdown", 18, 1, 36, 0, 127),
    _ee("multi_turn_offset", 20, 2, 0, -24576, 24576, signed=True),
    _ee("resolution_divider", 22, 1, 1, 1, 4),
    _rw("torque_enable", 24, 1, 0, 0, 1),
    _rw("led", 25, 1, 0, 0, 1),
    _rw("d_gain", 26, 1, 0, 0, 254),
    _rw("i_gain", 27, 1, 0, 0, 254),
    _rw("p_gain", 28, 1, 32, 0, 254),
    _rw("goal_position", 30, 2, 2048, 0, 4095),
    _rw("moving_speed", 32, 2, 0, 0, 1023),
    _rw("torque_limit", 34, 2, 1023, 0, 1023),
    _ro("present_position", 36, 2, 2048),
    _ro("present_speed", 38, 2),
    _ro("present_load", 40, 2),
    _ro("present_voltage", 42, 1, 120),
    _ro("present_temperature", 43, 1, 32),
    _ro("registered", 44, 1),
    _ro("moving", 46, 1),
    _rw("lock", 47, 1, 0, 0, 1),
    _rw("punch", 48, 2, 0, 0, 1023),
    _ro("realtime_tick", 50, 2),
    _ro("current", 68, 2, 2048),
    _rw("torque_control_mode_enable", 70, 1, 0, 0, 1),
    _rw("goal_torque", 71, 2, 0, 0, 2047),
    _rw("goal_acceleration", 73, 1, 0, 0, 254),
)

_MX64_P2_REGISTERS = (
    _ro("model_number", 0, 2),
    _ro("model_information", 2, 4),
    _ro("firmware_version", 6, 1),
    _ee("id", 7, 1, 1, 0, 252),
    _ee("baud_rate", 8, 1, 1, 0, 7),
    _ee("return_delay_time", 9, 1, 250, 0, 254),
    _ee("drive_mode", 10, 1, 0, 0, 5),
    _ee("operating_mode", 11, 1, 3, 0, 16),
    _ee("secondary_id", 12, 1, 255, 0, 255),
    _ee("protocol_type", 13, 1, 2, 1, 2),
    _ee("homing_offset", 20, 4, 0, -1_044_479, 1_044_479, signed=True),
    _ee("moving_threshold", 24, 4, 10, 0, 1023),
    _ee("temperature_limit", 31, 1, 80, 0, 100),
    _ee("max_voltage_limit", 32, 2, 160, 95, 160),
    _ee("min_voltage_limit", 34, 2, 95, 95, 160),
    _ee("pwm_limit", 36, 2, 885, 0, 885),
    _ee("current_limit", 38, 2, 1941, 0, 1941),
    _ee("acceleration_limit", 40, 4, 32767, 0, 32767),
    _ee("velocity_limit", 44, 4, 435, 0, 1023),
    _ee("max_position_limit", 48, 4, 4095, 0, 4095),
    _ee("min_position_limit", 52, 4, 0, 0, 4095),
    _ee("shutdown", 63, 1, 52, 0, 255),
    _rw("torque_enable", 64, 1, 0, 0, 1),
    _rw("led", 65, 1, 0, 0, 1),
    _rw("status_return_level", 68, 1, 2, 0, 2),
    _ro("registered_instruction", 69, 1),
    _ro("hardware_error_status", 70, 1),
    _rw("velocity_i_gain", 76, 2, 1920, 0, 16383),
    _rw("velocity_p_gain", 78, 2, 100, 0, 16383),
    _rw("position_d_gain", 80, 2, 0, 0, 16383),
    _rw("position_i_gain", 82, 2, 0, 0, 16383),
    _rw("position_p_gain", 84, 2, 850, 0, 16383),
    _rw("feedforward_2nd_gain", 88, 2, 0, 0, 16383),
    _rw("feedforward_1st_gain", 90, 2, 0, 0, 16383),
    _rw("bus_watchdog", 98, 1, 0, 0, 127),
    _rw("goal_pwm", 100, 2, 0, -885, 885, signed=True),
    _rw("goal_current", 102, 2, 0, -1941, 1941, signed=True),
    _rw("goal_velocity", 104, 4, 0, -1023, 1023, signed=True),
    _rw("profile_acceleration", 108, 4, 0, 0, 32767),
    _rw("profile_velocity", 112, 4, 0, 0, 32767),
    _rw("goal_position", 116, 4, 2048, 0, 4095),
    _ro("realtime_tick", 120, 2),
    _ro("moving", 122, 1),
    _ro("moving_status", 123, 1),
    _ro("present_pwm", 124, 2, signed=True),
    _ro("present_current", 126, 2, signed=True),
    _ro("present_velocity", 128, 4, signed=True),
    _ro("present_position", 132, 4, 2048, signed=True),
    _ro("velocity_trajectory", 136, 4, signed=True),
    _ro("position_trajectory", 140, 4, signed=True),
    _ro("present_input_voltage", 144, 2, 120),
    _ro("present_temperature", 146, 1, 32),
)

AX12 = ServoProfile(
    key="ax12", title="AX-12A", model_number=12, protocol=1, table=1, firmware_version=24,
    ticks=1024, range_rad=math.radians(300.0), center_tick=512, default_baud=1_000_000,
    no_load_speed_rad_s=59.0 * RPM_TO_RAD_S, speed_unit_rad_s=0.111 * RPM_TO_RAD_S,
    registers=_AX12_REGISTERS,
    gains=("cw_compliance_margin", "ccw_compliance_margin", "cw_compliance_slope",
           "ccw_compliance_slope"),
    has_bulk_read=False,
)
MX64_P1 = ServoProfile(
    key="mx64-p1", title="MX-64 (1.0 firmware)", model_number=310, protocol=1, table=1,
    firmware_version=36, ticks=4096, range_rad=2.0 * math.pi, center_tick=2048,
    default_baud=57600, no_load_speed_rad_s=63.0 * RPM_TO_RAD_S,
    speed_unit_rad_s=0.114 * RPM_TO_RAD_S, registers=_MX64_P1_REGISTERS,
    gains=("p_gain", "i_gain", "d_gain"), has_bulk_read=True,
)
MX64_P2 = ServoProfile(
    key="mx64-p2", title="MX-64 (2.0 firmware)", model_number=311, protocol=2, table=2,
    firmware_version=41, ticks=4096, range_rad=2.0 * math.pi, center_tick=2048,
    default_baud=57600, no_load_speed_rad_s=63.0 * RPM_TO_RAD_S,
    speed_unit_rad_s=0.229 * RPM_TO_RAD_S, registers=_MX64_P2_REGISTERS,
    gains=("position_p_gain", "position_i_gain", "position_d_gain"), has_bulk_read=True,
)

# The 2.0 firmware with Protocol Type (13) = 1: Protocol 1.0 framing over the 2.0 table
# (reference 8.2 pitfall); for a bus shared with AX-12s, which speak only 1.0.
MX64_P2_ON_P1 = replace(
    MX64_P2, key="mx64-p2-p1", title="MX-64 (2.0 firmware, Protocol 1.0 framing)", protocol=1,
    registers=tuple(replace(r, default=1) if r.name == "protocol_type" else r
                    for r in _MX64_P2_REGISTERS),
)

PROFILES: dict[str, ServoProfile] = {
    p.key: p for p in (AX12, MX64_P1, MX64_P2, MX64_P2_ON_P1)}
BY_MODEL: dict[int, ServoProfile] = {p.model_number: p for p in (AX12, MX64_P1, MX64_P2)}


def get_profile(key: str) -> ServoProfile:
    """The profile called ``key`` (``ax12``, ``mx64-p1``, ``mx64-p2``)."""
    try:
        return PROFILES[key]
    except KeyError:
        raise ConfigError(f"unknown servo profile {key!r}; known: {', '.join(PROFILES)}") from None

