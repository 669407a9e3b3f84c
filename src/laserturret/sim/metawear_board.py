"""A MetaMotionR emulated at the GATT level, for tests, benchmarks and the sim backend.

The board speaks the real MetaWear bytes through :class:`EmulatedTransport`, which
implements the client's :class:`~laserturret.devices.metawear.transport.GattTransport`
seam. Like the real board:

- module state (fusion, sensors, subscriptions, LED, recorded events) survives a
  disconnect and is wiped only by a reset (``fe 01``); a reconnecting client that
  enables notifications gets the old stream at once;
- quaternions (100 Hz of board time) flow only when every configuration step is
  done: fusion mode, acc + gyro (+ mag with its repetitions in NDoF) configured,
  interrupt-enabled and started, the quaternion output bit set, fusion enabled and
  the register subscribed;
- on link loss the commands recorded on the disconnect event run.

Time is the board's own (``t_s``), moved by :meth:`MetaMotionR.advance`; tests drive
it explicitly. ``realtime=True`` makes the board follow the loop clock while a link
is up (the ``sim`` backend and the benchmark).

Advertising: a board not linked to a central advertises its ``name`` and the MetaWear
service at ``rssi_dbm`` (:attr:`MetaMotionR.advertisement`); :class:`EmulatedAirwaves`
is the scan seam (:class:`~laserturret.devices.metawear.transport.BleScanner`) over a
set of boards.

Fault hooks: :meth:`MetaMotionR.drop_link`, ``drop_link_after_writes`` (mid-setup),
``advertising = False`` (out of range),
``data_delay_s``, :meth:`MetaMotionR.drop_next_data`, ``data_loss_probability``,
:meth:`MetaMotionR.send_raw` (a malformed notification).
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import math
import random
import struct
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Final, Protocol

from numpy.typing import ArrayLike

from laserturret.devices.metawear import codec
from laserturret.devices.metawear.codec import FusionMode, Module
from laserturret.devices.metawear.transport import (
    Advertisement,
    DisconnectCallback,
    NotifyCallback,
    TransportFactory,
)
from laserturret.errors import DeviceIOError, DeviceNotFoundError
from laserturret.geometry.frames import (
    IDENTITY_QUAT,
    Quat,
    quat_from_yaw,
    quat_normalize,
    quat_slerp,
    quat_tuple,
)

FUSION_PERIOD_S: Final = 1.0 / codec.FUSION_RATE_HZ
"""The Bosch filter's fixed output period."""
REALTIME_STEP_S: Final = 0.005
"""Real-time mode wakes twice per fusion period, so samples leave within ~5 ms."""
_TIME_EPS_S: Final = 1e-9
"""Slack for float time comparisons (sample times are k * 10 ms)."""
LOG_TICK_S: Final = 48 / 32768
"""One tick of the logging clock: 48 / 32768 s (1.46484375 ms), as the SDK counts it."""
LOGGING_TIME: Final = 0x04
"""Logging register holding the clock tick and the reset UID (read as ``0b 84``)."""
LOGGING_REMOVE_ALL: Final = 0x0A
"""Logging register that removes every logger (``0b 0a``)."""

MMR_MODULES: Final[Mapping[int, bytes | None]] = {
    0x01: bytes.fromhex("0000"),
    0x02: bytes.fromhex("0000"),
    0x03: bytes.fromhex("0101"),
    0x04: bytes.fromhex("010000030102"),
    0x05: bytes.fromhex("00010303030301"),
    0x06: None,
    0x07: bytes.fromhex("0000"),
    0x08: bytes.fromhex("0000"),
    0x09: bytes.fromhex("00001c"),
    0x0A: bytes.fromhex("00001c"),
    0x0B: bytes.fromhex("000208802b0000"),
    0x0C: bytes.fromhex("000008"),
    0x0D: bytes.fromhex("0001"),
    0x0F: bytes.fromhex("000108"),
    0x10: None,
    0x11: bytes.fromhex("0003"),
    0x12: bytes.fromhex("0000"),
    0x13: bytes.fromhex("0001"),
    0x14: bytes.fromhex("0000"),
    0x15: bytes.fromhex("0001"),
    0x16: None,
    0x17: None,
    0x18: None,
    0x19: bytes.fromhex("00000300060002000100"),
    0xFE: bytes.fromhex("0002"),
}
"""Discovery table of a MetaMotion R (the SDK test harness's, reference section 2.2)."""

MMRL_MODULES: Final[Mapping[int, bytes | None]] = {
    **MMR_MODULES,
    0x02: bytes.fromhex("000103"),
    0x03: bytes.fromhex("0102"),
    0x11: bytes.fromhex("000a"),
    0x12: None,
    0x14: None,
    0x15: bytes.fromhex("0002"),
    0x19: bytes.fromhex("00030300060002000100"),
    0xFE: bytes.fromhex("0006"),
}
"""A MetaMotion RL on current firmware: newer revisions (mag stop, LED delay)."""


class OrientationSource(Protocol):
    """Where the emulated board's orientation comes from."""

    def orientation_at(self, t_s: float) -> Quat:
        """Unit quaternion (x, y, z, w), sensor -> IMU world, at board time ``t_s``."""
        ...


class ScriptedMotion:
    """Orientation through key frames ``(t_s, (x, y, z, w))``, slerp between, ends held."""

    def __init__(self, keyframes: Sequence[tuple[float, ArrayLike]]) -> None:
        """Key frames ``(t_s, q)`` with increasing times; ``q`` of any non-zero length.

        Raises:
            ValueError: no key frame, times not increasing, or a zero quaternion.
        """
        if not keyframes:
            raise ValueError("ScriptedMotion needs at least one key frame")
        times = [t for t, _ in keyframes]
        if any(b <= a for a, b in itertools.pairwise(times)):
            raise ValueError("key frame times must increase")
        self._times = times
        self._quats = [quat_tuple(quat_normalize(q)) for _, q in keyframes]

    @classmethod
    def still(cls, q: ArrayLike = IDENTITY_QUAT) -> ScriptedMotion:
        """One pose forever (identity by default)."""
        return cls([(0.0, q)])

    @classmethod
    def yaw_sweep(cls, amplitude_rad: float, period_s: float, cycles: int) -> ScriptedMotion:
        """Yaw back and forth by ``±amplitude_rad``, ``cycles`` times, from yaw 0."""
        quarter = period_s / 4.0
        frames: list[tuple[float, ArrayLike]] = [(0.0, IDENTITY_QUAT)]
        for c in range(cycles):
            t0 = c * period_s
            frames += [(t0 + quarter, quat_from_yaw(amplitude_rad)),
                       (t0 + 3.0 * quarter, quat_from_yaw(-amplitude_rad)),
                       (t0 + period_s, IDENTITY_QUAT)]
        return cls(frames)

    def orientation_at(self, t_s: float) -> Quat:
        times = self._times
        if t_s <= times[0]:
            return self._quats[0]
        if t_s >= times[-1]:
            return self._quats[-1]
        i = next(k for k in range(1, len(times)) if times[k] >= t_s)
        u = (t_s - times[i - 1]) / (times[i] - times[i - 1])
        return quat_slerp(self._quats[i - 1], self._quats[i], u)


@dataclass
class SensorState:
    """acc / gyro / mag: configured, interrupt enabled, running."""

    config: bytes | None = None
    interrupt: bool = False
    running: bool = False


@dataclass(frozen=True, slots=True)
class HapticPulse:
    """One haptic command as the board received it."""

    duty: int
    width_ms: int
    mode: int
    t_s: float


@dataclass
class BoardState:
    """Everything that survives a disconnect (wiped by reset)."""

    fusion_mode: int = 0
    fusion_ranges: int = 0
    fusion_output: int = 0
    fusion_enabled: bool = False
    quaternion_subscribed: bool = False
    switch_subscribed: bool = False
    sensors: dict[int, SensorState] = field(default_factory=lambda: {
        Module.ACCELEROMETER: SensorState(),
        Module.GYRO: SensorState(),
        Module.MAGNETOMETER: SensorState(),
    })
    mag_repetitions: bytes | None = None
    led_patterns: dict[int, bytes] = field(default_factory=dict)
    led_playing: bool = False
    events: dict[int, tuple[bytes, bytes]] = field(default_factory=dict)
    """event id -> (source, command)."""
    pending_event: tuple[bytes, bytes, int] | None = None
    next_event_id: int = 0
    connection_parameters: bytes | None = None


class EmulatedTransport:
    """One connection to an emulated board (the :class:`GattTransport` seam)."""

    def __init__(self, board: MetaMotionR, on_disconnect: DisconnectCallback) -> None:
        self._board = board
        self.on_disconnect = on_disconnect
        self.linked = False
        self.notify: NotifyCallback | None = None

    async def connect(self) -> None:
        await asyncio.sleep(0)
        self._board._attach(self)

    async def disconnect(self) -> None:
        if self.linked:
            self._board._detach(self, notify_host=False)

    def has_service(self, uuid: str) -> bool:
        if not self.linked:
            raise DeviceIOError("emulated link is down")
        if self._board.bootloader:
            return uuid == codec.METABOOT_SERVICE
        return uuid == codec.METAWEAR_SERVICE

    async def read(self, uuid: str) -> bytes:
        await asyncio.sleep(0)
        if not self.linked:
            raise DeviceIOError("emulated link is down")
        try:
            return self._board.device_information[uuid].encode("ascii")
        except KeyError:
            raise DeviceIOError(f"emulated board has no readable characteristic {uuid}") from None

    async def write(self, uuid: str, data: bytes, *, response: bool) -> None:
        await asyncio.sleep(0)
        if not self.linked:
            raise DeviceIOError("emulated link is down")
        if uuid != codec.COMMAND_CHAR:
            raise DeviceIOError(f"emulated board: {uuid} is not writable")
        self._board._on_write(bytes(data), response)

    async def start_notify(self, uuid: str, callback: NotifyCallback) -> None:
        await asyncio.sleep(0)
        if not self.linked or uuid != codec.NOTIFY_CHAR:
            raise DeviceIOError(f"emulated board: cannot notify on {uuid}")
        self.notify = callback
        self._board._on_cccd_enabled()

    async def stop_notify(self, uuid: str) -> None:
        await asyncio.sleep(0)
        if not self.linked:
            raise DeviceIOError("emulated link is down")
        self.notify = None


class EmulatedAirwaves:
    """The scan seam over emulated boards: what they advertise, and links to them."""

    def __init__(self, boards: Sequence[MetaMotionR]) -> None:
        self.boards = list(boards)

    async def scan(self, timeout_s: float) -> list[Advertisement]:
        """The advertisements of the boards in range and not linked (no waiting)."""
        await asyncio.sleep(0)
        return [a for a in (b.advertisement for b in self.boards) if a is not None]

    def transport_factory(self, address: str) -> TransportFactory:
        """Transports to the board at ``address``."""
        for board in self.boards:
            if board.address == address:
                return board.transport_factory
        raise DeviceNotFoundError(f"no emulated board at {address}")


class MetaMotionR:
    """The emulated board. See the module docstring.

    Args:
        source: orientation over board time.
        modules: discovery table (``None`` = module absent).
        bootloader: the board is in MetaBoot mode (only the DFU service).
        realtime: advance board time with the loop clock while linked.
        seed: for ``data_loss_probability``.
        address, name, rssi_dbm: what a scan hears (:attr:`advertisement`).
    """

    def __init__(
        self,
        source: OrientationSource,
        *,
        model: str = "5",
        firmware: str = "1.7.3",
        modules: Mapping[int, bytes | None] = MMR_MODULES,
        bootloader: bool = False,
        battery_pct: int = 99,
        battery_mv: int = 4148,
        realtime: bool = False,
        seed: int = 0,
        address: str = "C8:4B:AA:00:00:01",
        name: str = "MetaWear",
        rssi_dbm: int = -60,
    ) -> None:
        self.source = source
        self.address = address
        self.name = name
        self.rssi_dbm = rssi_dbm
        self.device_information: dict[str, str] = {
            codec.DIS_MANUFACTURER_CHAR: "MbientLab Inc",
            codec.DIS_MODEL_CHAR: model,
            codec.DIS_FIRMWARE_CHAR: firmware,
            codec.DIS_HARDWARE_CHAR: "0.4",
            codec.DIS_SERIAL_CHAR: "065A7B",
        }
        self.modules = dict(modules)
        self.bootloader = bootloader
        self.battery_pct = battery_pct
        self.battery_mv = battery_mv
        self.realtime = realtime
        self.advertising = True
        """Fault hook: False = out of range, connects fail with DeviceNotFoundError."""
        self.data_delay_s = 0.0
        """Fault hook: sensor data (quaternion, button) leaves this much later."""
        self.reset_uid = 0
        """Counts board resets; the logging time read reports it (one byte)."""
        self.data_loss_probability = 0.0
        """Fault hook: each sensor-data notification is lost with this probability."""
        self.drop_link_after_writes: int | None = None
        """Fault hook: lose the link right after this many more command writes."""
        self.state = BoardState()
        self.t_s = 0.0
        self.button_pressed = False
        self.writes: list[bytes] = []
        """Every command written, in order (tests assert on it)."""
        self.write_rule_violations: list[bytes] = []
        """Commands over 20 bytes, or written with the wrong response mode."""
        self.unknown_writes: list[bytes] = []
        self.haptic_pulses: list[HapticPulse] = []
        self.quaternions_sent = 0
        self.data_dropped = 0
        self.connections = 0
        self.disconnect_event_runs = 0
        self._link: EmulatedTransport | None = None
        self._rng = random.Random(seed)
        self._drop_next = 0
        self._delayed: deque[tuple[float, bytes]] = deque()
        self._fusion_t0_s = 0.0
        self._fusion_k = 1
        self._was_ready = False
        self._ticker: asyncio.Task[None] | None = None

    # --- scenario side -------------------------------------------------------------

    @property
    def now_ns(self) -> int:
        """Board time in ns: inject as the client's clock for deterministic stamps."""
        return round(self.t_s * 1e9)

    @property
    def linked(self) -> bool:
        """Whether a central is connected."""
        return self._link is not None

    @property
    def advertisement(self) -> Advertisement | None:
        """What a scan hears from this board; None while linked or out of range."""
        if not self.advertising or self.linked:
            return None
        service = codec.METABOOT_SERVICE if self.bootloader else codec.METAWEAR_SERVICE
        return Advertisement(self.address, self.name, self.rssi_dbm, (service,))

    def transport_factory(self, on_disconnect: DisconnectCallback) -> EmulatedTransport:
        """The client's :data:`TransportFactory`: a fresh transport to this board."""
        return EmulatedTransport(self, on_disconnect)

    @property
    def streaming(self) -> bool:
        """Every fusion configuration step is done (quaternions are produced)."""
        s = self.state
        if s.fusion_mode not in (FusionMode.NDOF, FusionMode.IMU_PLUS):
            return False
        needed = [Module.ACCELEROMETER, Module.GYRO]
        if s.fusion_mode == FusionMode.NDOF:
            needed.append(Module.MAGNETOMETER)
        sensors_ok = all(
            s.sensors[m].config is not None and s.sensors[m].interrupt and s.sensors[m].running
            for m in needed
        )
        if s.fusion_mode == FusionMode.NDOF and s.mag_repetitions is None:
            return False
        return (
            sensors_ok
            and bool(s.fusion_output & codec.FUSION_OUTPUT_QUATERNION)
            and s.fusion_enabled
            and s.quaternion_subscribed
        )

    @property
    def idle(self) -> bool:
        """Nothing left running: fusion, sensors, subscriptions, LED and events off."""
        s = self.state
        return (
            not s.fusion_enabled
            and s.fusion_output == 0
            and not s.quaternion_subscribed
            and not s.switch_subscribed
            and not any(x.running or x.interrupt for x in s.sensors.values())
            and not s.led_patterns
            and not s.led_playing
            and not s.events
        )

    @property
    def led_on(self) -> dict[int, bytes]:
        """Channel -> pattern payload of the patterns playing now (empty = dark)."""
        return dict(self.state.led_patterns) if self.state.led_playing else {}

    def advance(self, dt_s: float) -> None:
        """Move board time forward, sending the samples and delayed data that fall due."""
        if dt_s < 0.0:
            raise ValueError("board time cannot go back")
        target = self.t_s + dt_s
        self._update_ready()
        while True:
            emit_at = (
                self._fusion_t0_s + self._fusion_k * FUSION_PERIOD_S
                if self._was_ready
                else math.inf
            )
            due_at = self._delayed[0][0] if self._delayed else math.inf
            t = min(emit_at, due_at)
            if t > target + _TIME_EPS_S:
                break
            self.t_s = max(self.t_s, t)
            if due_at <= emit_at:
                self._send(self._delayed.popleft()[1])
            else:
                self._fusion_k += 1
                q = self.source.orientation_at(t)
                self._send_data(codec.encode_quaternion(*q))
                self.quaternions_sent += 1
        self.t_s = target

    def press_button(self) -> None:
        """The user presses the button."""
        self._set_button(True)

    def release_button(self) -> None:
        """The user releases the button."""
        self._set_button(False)

    def drop_link(self) -> None:
        """Fault hook: the radio link is lost (the board runs its disconnect event)."""
        if self._link is not None:
            self._detach(self._link, notify_host=True)

    def drop_next_data(self, count: int) -> None:
        """Fault hook: lose the next ``count`` sensor-data notifications."""
        self._drop_next += count

    def send_raw(self, data: bytes) -> None:
        """Fault hook: send arbitrary notification bytes now (e.g. a malformed one)."""
        self._send(data)

    # --- link ----------------------------------------------------------------------

    def _attach(self, transport: EmulatedTransport) -> None:
        if not self.advertising:
            raise DeviceNotFoundError("emulated board is not advertising")
        if self._link is not None:
            raise DeviceIOError("emulated board already has a central")
        self._link = transport
        transport.linked = True
        self.connections += 1
        if self.realtime:
            self._ticker = asyncio.get_running_loop().create_task(
                self._run_realtime(), name="metamotionr-clock"
            )

    def _detach(self, transport: EmulatedTransport, *, notify_host: bool) -> None:
        if self._link is not transport:
            return
        self._link = None
        transport.linked = False
        transport.notify = None
        self._delayed.clear()
        if self._ticker is not None:
            self._ticker.cancel()
            self._ticker = None
        self._run_disconnect_event()
        if notify_host:
            transport.on_disconnect()

    def _run_disconnect_event(self) -> None:
        source = bytes(codec.DISCONNECT_EVENT)
        commands = [cmd for src, cmd in self.state.events.values() if src == source]
        if commands:
            self.disconnect_event_runs += 1
        for cmd in commands:
            self._execute(cmd)

    async def _run_realtime(self) -> None:
        loop = asyncio.get_running_loop()
        last = loop.time()
        with contextlib.suppress(asyncio.CancelledError):
            while True:
                await asyncio.sleep(REALTIME_STEP_S)
                now = loop.time()
                self.advance(now - last)
                last = now

    def _on_cccd_enabled(self) -> None:
        # State outlived the last link: a still-running stream shows up at once.
        self._update_ready()
        if self._was_ready:
            self._send_data(codec.encode_quaternion(*self.source.orientation_at(self.t_s)))

    def _send(self, data: bytes) -> None:
        link = self._link
        if link is not None and link.notify is not None:
            link.notify(data)

    def _send_data(self, data: bytes) -> None:
        if self._link is None or self._link.notify is None:
            return
        if self._drop_next > 0:
            self._drop_next -= 1
            self.data_dropped += 1
            return
        if self.data_loss_probability > 0.0 and self._rng.random() < self.data_loss_probability:
            self.data_dropped += 1
            return
        if self.data_delay_s > 0.0:
            self._delayed.append((self.t_s + self.data_delay_s, data))
        else:
            self._send(data)

    def _set_button(self, pressed: bool) -> None:
        self.button_pressed = pressed
        if self.state.switch_subscribed:
            self._send_data(codec.encode_switch(pressed))

    def _update_ready(self) -> None:
        ready = self.streaming
        if ready and not self._was_ready:
            self._reset_filter()
        self._was_ready = ready

    def _reset_filter(self) -> None:
        self._fusion_t0_s = self.t_s
        self._fusion_k = 1

    # --- commands ------------------------------------------------------------------

    def _on_write(self, data: bytes, response: bool) -> None:
        self.writes.append(data)
        if (
            not data
            or len(data) > codec.MAX_PACKET_LEN
            or response != (data[0] == Module.MACRO)
        ):
            self.write_rule_violations.append(data)
        self._execute(data, reply=True)
        if self.drop_link_after_writes is not None:
            self.drop_link_after_writes -= 1
            if self.drop_link_after_writes <= 0:
                self.drop_link_after_writes = None
                self.drop_link()

    def _reply(self, data: bytes, reply: bool) -> None:
        if reply:
            self._send(data)

    def _execute(self, data: bytes, *, reply: bool = False) -> None:
        if len(data) < 2:
            self.unknown_writes.append(data)
            return
        module, register, payload = data[0], data[1], data[2:]
        s = self.state
        if register == codec.READ_BIT and not payload:
            info = self.modules.get(module)
            self._reply(codec.encode_module_info(module, info), reply)
            return
        handled = True
        if module == Module.SWITCH and register == 0x01 and len(payload) == 1:
            s.switch_subscribed = payload[0] == 1
        elif module == Module.SWITCH and register == 0x81 and not payload:
            self._reply(bytes((0x01, 0x81, int(self.button_pressed))), reply)
        elif module == Module.LED:
            handled = self._led(register, payload)
        elif module in (Module.ACCELEROMETER, Module.GYRO, Module.MAGNETOMETER):
            handled = self._sensor(module, register, payload)
        elif module == Module.HAPTIC and register == 0x01 and len(payload) == 4:
            duty, width, mode = struct.unpack("<BHB", payload)
            self.haptic_pulses.append(HapticPulse(duty, width, mode, self.t_s))
        elif module == Module.DATA_PROCESSOR and register == 0x08 and not payload:
            pass  # this emulator creates no processors: nothing to remove
        elif module == Module.EVENT:
            handled = self._event(register, payload, reply)
        elif module == Module.SETTINGS and register == 0x09 and len(payload) == 8:
            s.connection_parameters = bytes(payload)
        elif module == Module.SETTINGS and register == 0x8C and not payload:
            self._reply(codec.encode_battery(self.battery_pct, self.battery_mv), reply)
        elif module == Module.SENSOR_FUSION:
            handled = self._fusion(register, payload, reply)
        elif module == Module.DEBUG:
            handled = self._debug(register, payload)
        elif module == Module.LOGGING:
            handled = self._logging(register, payload, reply)
        else:
            handled = False
        if not handled:
            self.unknown_writes.append(data)
        self._update_ready()

    def _logging(self, register: int, payload: bytes, reply: bool) -> bool:
        """The logging module, as far as a client's start-up and tear-down use it.

        The official SDK reads the logging clock while it initialises (``0b 84``; the
        board answers ``0b 84 <u32 tick> <u8 reset uid>``, a tick being
        :data:`LOG_TICK_S`) and removes every logger when it tears down (``0b 0a``).
        This emulator keeps no log, so removal has nothing to do.
        """
        if register == LOGGING_TIME | codec.READ_BIT and not payload:
            tick = round(self.t_s / LOG_TICK_S) & 0xFFFFFFFF
            self._reply(struct.pack("<BBIB", Module.LOGGING, register, tick,
                                    self.reset_uid), reply)
            return True
        return register == LOGGING_REMOVE_ALL and not payload

    def _led(self, register: int, payload: bytes) -> bool:
        s = self.state
        if register == 0x03 and len(payload) == 15 and payload[0] <= 2:
            s.led_patterns[payload[0]] = bytes(payload)
        elif register == 0x01 and len(payload) == 1:
            s.led_playing = payload[0] in (1, 2)
        elif register == 0x02 and len(payload) == 1:
            s.led_playing = False
            if payload[0] == 1:
                s.led_patterns.clear()
        else:
            return False
        return True

    def _sensor(self, module: int, register: int, payload: bytes) -> bool:
        sensor = self.state.sensors[module]
        if register == 0x01 and len(payload) == 1:
            sensor.running = payload[0] == 1
        elif register == 0x02 and len(payload) == 2:
            enable, disable = payload
            sensor.interrupt = (sensor.interrupt or bool(enable)) and not disable
        elif register == 0x03 and len(payload) == (1 if module == Module.MAGNETOMETER else 2):
            sensor.config = bytes(payload)
        elif module == Module.MAGNETOMETER and register == 0x04 and len(payload) == 2:
            self.state.mag_repetitions = bytes(payload)
        else:
            return False
        return True

    def _event(self, register: int, payload: bytes, reply: bool) -> bool:
        s = self.state
        if register == 0x02 and len(payload) == 6:
            s.pending_event = (bytes(payload[:3]), bytes(payload[3:5]), payload[5])
        elif register == 0x03 and s.pending_event is not None:
            source, header, n = s.pending_event
            s.pending_event = None
            if len(payload) != n:
                return False
            event_id = s.next_event_id
            s.next_event_id += 1
            s.events[event_id] = (source, header + payload)
            self._reply(codec.encode_event_recorded(event_id), reply)
        elif register == 0x04 and len(payload) == 1:
            s.events.pop(payload[0], None)
        elif register == 0x05 and not payload:
            s.events.clear()
        else:
            return False
        return True

    def _fusion(self, register: int, payload: bytes, reply: bool) -> bool:
        s = self.state
        if register == 0x01 and len(payload) == 1:
            s.fusion_enabled = payload[0] == 1
            self._was_ready = False  # writing enable resets the filter
        elif register == 0x02 and len(payload) == 2:
            s.fusion_mode, s.fusion_ranges = payload
            self._was_ready = False  # a mode change resets the filter
        elif register == 0x03 and len(payload) == 2:
            s.fusion_output = (s.fusion_output | payload[0]) & ~payload[1] & 0x7F
        elif register == 0x07 and len(payload) == 1:
            s.quaternion_subscribed = payload[0] == 1
        elif register == 0x82 and not payload:
            self._reply(bytes((0x19, 0x82, s.fusion_mode, s.fusion_ranges)), reply)
        else:
            return False
        return True

    def _debug(self, register: int, payload: bytes) -> bool:
        if register == 0x01 and not payload:
            self.state = BoardState()
            self._was_ready = False
            self.reset_uid = (self.reset_uid + 1) & 0xFF
            self.drop_link()
        elif register == 0x06 and not payload:
            self.drop_link()
        elif register == 0x03 and payload[:3] == b"\x01\x01\x00" and len(payload) == 4:
            self._set_button(payload[3] == 1)
        else:
            return False
        return True
