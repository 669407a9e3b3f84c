"""Find the robot's devices without changing them: serial ports, servos, Kobuki, bracelets.

Everything here only reads. Servos are pinged (Protocol 2.0 broadcast ping, Protocol 1.0
one ID at a time) and their model number and firmware read; nothing is written to them,
least of all an ID or a baud rate. A Kobuki is first only listened to (it streams
feedback at 50 Hz unasked); only a port that carries Kobuki packets is sent the
version/UDID request, which changes nothing on the base. MetaWear boards are heard
advertising through the :class:`~laserturret.devices.metawear.transport.BleScanner`
seam, then their Device Information service is read over a short connection.

The probes block (pyserial, dynamixel-sdk); :func:`scan` runs each in a worker thread.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import os
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import dynamixel_sdk as sdk
import serial
from serial.tools import list_ports

from laserturret.devices.dynamixel.profiles import BY_MODEL, PROFILES
from laserturret.devices.kobuki.codec import (
    ExtraRequest,
    FirmwareVersion,
    HardwareVersion,
    PacketFinder,
    RequestExtra,
    Udid,
    decode_feedback,
    encode_packet,
)
from laserturret.devices.metawear import codec as mw
from laserturret.devices.metawear.transport import Advertisement, BleScanner
from laserturret.errors import DeviceError
from laserturret.log import get_logger

_LOG = get_logger("devices.scan")

#: The rates tried by default: the MX-64's factory 57600 and the AX-12's 1 Mbps.
DEFAULT_BAUDS: tuple[int, ...] = (57600, 1_000_000)
#: Every unicast ID a servo can have.
ALL_IDS = range(0, 253)
#: The Kobuki's fixed line speed.
KOBUKI_BAUD = 115200
#: A Kobuki sends feedback every 20 ms: half a second of silence means no Kobuki.
KOBUKI_LISTEN_S = 0.5
#: The driver's own bound for the version/UDID answers.
KOBUKI_ANSWER_S = 2.0
#: The request goes again this often until answered (the driver does the same).
KOBUKI_REQUEST_EVERY_S = 0.1
#: Serial read timeout while polling: sleeps in select() instead of spinning.
POLL_S = 0.001
#: Stable names the udev rules of docs/bringup.md give the two serial devices.
UDEV_KOBUKI = "/dev/kobuki"
UDEV_DYNAMIXEL = "/dev/dynamixel"

# USB identities (vendor id, product id) -> adapter name. The Kobuki's FTDI FT232R
# shares 0403:6001 with the old USB2Dynamixel; the Kobuki is told by its serial
# number ("kobuki_...", set at the factory) or its description.
KOBUKI_FTDI = (0x0403, 0x6001)
DYNAMIXEL_ADAPTERS: dict[tuple[int, int], str] = {
    (0x0403, 0x6014): "ROBOTIS U2D2",
    (0x16D0, 0x06A7): "Xevelabs USB2AX",
    (0xFFF1, 0xFF48): "ROBOTIS OpenCM9.04",
    (0x0483, 0x5740): "ROBOTIS OpenCR",
}


class PortKind(StrEnum):
    """What a serial port looks like from its USB identity alone."""

    KOBUKI = "kobuki"
    DYNAMIXEL_ADAPTER = "dynamixel-adapter"
    USB_SERIAL = "usb-serial"
    GIVEN = "given"
    """Named with ``--port`` and not a known USB device (a simulator's pty, say)."""


@dataclass(frozen=True, slots=True)
class SerialPort:
    """A serial port and its USB identity (``None`` fields: not a USB device)."""

    path: str
    device: str
    kind: PortKind
    adapter: str | None = None
    vid: int | None = None
    pid: int | None = None
    serial_number: str | None = None
    description: str | None = None
    manufacturer: str | None = None

    @property
    def udev_name(self) -> str | None:
        """The stable name the bring-up udev rules give this device, if any."""
        if self.kind is PortKind.KOBUKI:
            return UDEV_KOBUKI
        if self.kind is PortKind.DYNAMIXEL_ADAPTER:
            return UDEV_DYNAMIXEL
        return None

    @property
    def probe_dynamixel(self) -> bool:
        """Worth pinging servos on (anything but a recognised Kobuki)."""
        return self.kind is not PortKind.KOBUKI

    @property
    def probe_kobuki(self) -> bool:
        """Worth listening for a Kobuki on (anything but a known Dynamixel adapter)."""
        return self.kind is not PortKind.DYNAMIXEL_ADAPTER


@dataclass(frozen=True, slots=True)
class DynamixelServo:
    """A servo that answered a ping. ``profile`` is our profile key, None if unknown."""

    id: int
    model_number: int
    model: str | None
    firmware: int | None
    protocol: int
    baud: int
    profile: str | None


@dataclass(frozen=True, slots=True)
class KobukiIdentity:
    """A Kobuki's answers to the version/UDID request (None: not answered in time)."""

    firmware: str | None
    hardware: str | None
    udid: str | None


@dataclass(frozen=True, slots=True)
class PortReport:
    """What answered on one port; ``error`` says why a probe could not run."""

    port: SerialPort
    dynamixel: tuple[DynamixelServo, ...] = ()
    kobuki: KobukiIdentity | None = None
    error: str | None = None


@dataclass(frozen=True, slots=True)
class BoardReport:
    """A MetaWear board heard advertising; DIS strings None if it could not be read."""

    address: str
    name: str | None
    rssi_dbm: int | None
    model: str | None = None
    firmware: str | None = None
    error: str | None = None


@dataclass(frozen=True, slots=True)
class ScanReport:
    """Everything a scan found. ``bluetooth_error`` set: no BLE scan was possible."""

    ports: tuple[PortReport, ...]
    metawear: tuple[BoardReport, ...]
    bluetooth_error: str | None = None
    bluetooth_skipped: bool = False


@dataclass(frozen=True, slots=True)
class ScanOptions:
    """What to try. ``reply_extra_ms`` widens the SDK's reply window (busy hosts)."""

    bauds: tuple[int, ...] = DEFAULT_BAUDS
    protocols: tuple[int, ...] = (1, 2)
    ids: Sequence[int] = ALL_IDS
    reply_extra_ms: float = 0.0
    kobuki_listen_s: float = KOBUKI_LISTEN_S
    kobuki_answer_s: float = KOBUKI_ANSWER_S
    ble_timeout_s: float = 5.0
    extra_ports: tuple[str, ...] = ()


# --- serial ports ------------------------------------------------------------------------


def classify(vid: int | None, pid: int | None, serial_number: str | None,
             description: str | None) -> tuple[PortKind, str | None]:
    """The kind of port and adapter name for a USB identity (pure)."""
    if vid is None or pid is None:
        return PortKind.GIVEN, None
    text = f"{serial_number or ''} {description or ''}".lower()
    if (vid, pid) == KOBUKI_FTDI and "kobuki" in text:
        return PortKind.KOBUKI, "Kobuki (FTDI FT232R)"
    if (vid, pid) in DYNAMIXEL_ADAPTERS:
        return PortKind.DYNAMIXEL_ADAPTER, DYNAMIXEL_ADAPTERS[(vid, pid)]
    if (vid, pid) == KOBUKI_FTDI:
        return PortKind.USB_SERIAL, "FTDI FT232R (USB2Dynamixel or a generic adapter)"
    return PortKind.USB_SERIAL, None


def serial_ports(extra: Iterable[str] = (), comports: Iterable[Any] | None = None
                 ) -> list[SerialPort]:
    """USB serial ports of this machine, then each ``extra`` path not among them.

    ``comports`` replaces pyserial's ``list_ports.comports()`` (tests).
    """
    found: list[SerialPort] = []
    for info in (list_ports.comports() if comports is None else comports):
        if info.vid is None:
            continue  # a built-in UART: no robot device is wired to one
        kind, adapter = classify(info.vid, info.pid, info.serial_number, info.description)
        found.append(SerialPort(info.device, os.path.realpath(info.device), kind, adapter,
                                info.vid, info.pid, info.serial_number, info.description,
                                info.manufacturer))
    for path in extra:
        real = os.path.realpath(path)
        same = [p for p in found if p.device == real]
        if same:
            # The name given (a udev link, say) replaces the kernel's.
            found[found.index(same[0])] = dataclasses.replace(same[0], path=path)
        elif all(p.path != path for p in found):
            found.append(SerialPort(path, real, PortKind.GIVEN))
    return found


# --- Dynamixel ---------------------------------------------------------------------------


class _ScanPort(sdk.PortHandler):  # type: ignore[misc]
    """The SDK's port with an optional wider reply window and select() polling."""

    def __init__(self, path: str, reply_extra_ms: float) -> None:
        super().__init__(path)
        self._reply_extra_ms = reply_extra_ms

    def setPacketTimeout(self, packet_length: int) -> None:
        super().setPacketTimeout(packet_length)
        self.packet_timeout += self._reply_extra_ms

    def setupPort(self, cflag_baud: int) -> bool:
        ok: bool = super().setupPort(cflag_baud)
        self.ser.timeout = POLL_S
        return ok


def profile_key(model_number: int, protocol: int) -> str | None:
    """Our profile for a model number heard over ``protocol`` (pure)."""
    found = BY_MODEL.get(model_number)
    if found is None:
        return None
    if found.table == 2 and protocol == 1:
        return "mx64-p2-p1"
    return found.key if found.protocol == protocol else None


def _firmware_address(model_number: int) -> int:
    found = BY_MODEL.get(model_number)
    if found is not None:
        return found.reg("firmware_version").address
    return 2  # every Protocol 1.0 model keeps it at 2


def _servo(dxl_id: int, model: int, firmware: int | None, protocol: int,
           baud: int) -> DynamixelServo:
    key = profile_key(model, protocol)
    title = PROFILES[key].title if key is not None else None
    return DynamixelServo(dxl_id, model, title, firmware, protocol, baud, key)


def probe_dynamixel(path: str, options: ScanOptions) -> list[DynamixelServo]:
    """Every servo answering on ``path`` at each baud and protocol (blocking, read-only).

    Raises:
        DeviceError: the port cannot be opened.
    """
    found: list[DynamixelServo] = []
    for baud in options.bauds:
        port = _ScanPort(path, options.reply_extra_ms)
        try:
            if not port.setBaudRate(baud):
                _LOG.info("baud not supported by dynamixel-sdk", baud=baud)
                continue
        except (OSError, serial.SerialException) as err:
            raise DeviceError(f"cannot open {path}: {err}") from err
        try:
            for protocol in options.protocols:
                found += _ping_all(port, protocol, baud, options.ids)
        finally:
            port.closePort()
    return found


def _ping_all(port: Any, protocol: int, baud: int, ids: Sequence[int]) -> list[DynamixelServo]:
    ph = sdk.PacketHandler(1.0 if protocol == 1 else 2.0)
    found: list[DynamixelServo] = []
    if protocol == 2:
        answers, result = ph.broadcastPing(port)
        if result not in (sdk.COMM_SUCCESS, sdk.COMM_RX_TIMEOUT):
            # A reply cut short or garbled (two servos answering into line noise): the
            # SDK drops the lot, so ask once more.
            answers, result = ph.broadcastPing(port)
        for dxl_id, (model, firmware) in sorted(answers.items()):
            if dxl_id in ids:
                found.append(_servo(dxl_id, model, firmware, 2, baud))
        return found
    # Protocol 1.0 has no answered broadcast ping: one ID at a time.
    for dxl_id in ids:
        model, result, _ = ph.ping(port, dxl_id)
        if result == sdk.COMM_RX_CORRUPT:
            model, result, _ = ph.ping(port, dxl_id)  # garbled, not silent: once more
        if result != sdk.COMM_SUCCESS:
            continue
        firmware, result, _ = ph.read1ByteTxRx(port, dxl_id, _firmware_address(model))
        found.append(_servo(dxl_id, model, firmware if result == sdk.COMM_SUCCESS else None,
                            1, baud))
    return found


# --- Kobuki ------------------------------------------------------------------------------


def probe_kobuki(path: str, options: ScanOptions) -> KobukiIdentity | None:
    """The Kobuki on ``path``, or None if no Kobuki packet arrives (blocking).

    Raises:
        DeviceError: the port cannot be opened.
    """
    try:
        line = serial.Serial(path, KOBUKI_BAUD, timeout=POLL_S * 10)
    except (OSError, serial.SerialException) as err:
        raise DeviceError(f"cannot open {path}: {err}") from err
    with line:
        finder = PacketFinder()
        deadline = time.monotonic() + options.kobuki_listen_s
        heard = False
        while not heard and time.monotonic() < deadline:
            heard = any(decode_feedback(p).items for p in finder.feed(line.read(256)))
        if not heard:
            return None
        items: dict[type, Any] = {}
        wanted = (HardwareVersion, FirmwareVersion, Udid)
        request = encode_packet(RequestExtra(
            ExtraRequest.HARDWARE_VERSION | ExtraRequest.FIRMWARE_VERSION | ExtraRequest.UDID))
        deadline = time.monotonic() + options.kobuki_answer_s
        next_request = 0.0
        while len(items) < len(wanted) and time.monotonic() < deadline:
            if time.monotonic() >= next_request:
                line.write(request)
                next_request = time.monotonic() + KOBUKI_REQUEST_EVERY_S
            for payload in finder.feed(line.read(256)):
                for item in decode_feedback(payload).items:
                    if isinstance(item, wanted):
                        items[type(item)] = item

    def text(kind: type) -> str | None:
        return str(items[kind]) if kind in items else None

    return KobukiIdentity(text(FirmwareVersion), text(HardwareVersion), text(Udid))


def probe_port(port: SerialPort, options: ScanOptions) -> PortReport:
    """Kobuki first (it only listens), then servos, as the port's kind allows (blocking)."""
    try:
        kobuki = probe_kobuki(port.path, options) if port.probe_kobuki else None
        if kobuki is not None:
            return PortReport(port, kobuki=kobuki)
        servos = probe_dynamixel(port.path, options) if port.probe_dynamixel else []
    except DeviceError as err:
        return PortReport(port, error=str(err))
    return PortReport(port, dynamixel=tuple(servos))


# --- MetaWear ----------------------------------------------------------------------------


async def read_board(scanner: BleScanner, adv: Advertisement, timeout_s: float) -> BoardReport:
    """The board's model and firmware from its Device Information service."""
    transport = scanner.transport_factory(adv.address)(lambda: None)
    try:
        async with asyncio.timeout(timeout_s):
            await transport.connect()
            model = (await transport.read(mw.DIS_MODEL_CHAR)).decode("ascii", "replace")
            firmware = (await transport.read(mw.DIS_FIRMWARE_CHAR)).decode("ascii", "replace")
    except (DeviceError, TimeoutError) as err:
        return BoardReport(adv.address, adv.name, adv.rssi_dbm,
                           error=str(err) or type(err).__name__)
    finally:
        with contextlib.suppress(DeviceError):
            await transport.disconnect()
    return BoardReport(adv.address, adv.name, adv.rssi_dbm, model.strip("\x00 "),
                       firmware.strip("\x00 "))


async def scan_metawear(scanner: BleScanner, timeout_s: float
                        ) -> tuple[tuple[BoardReport, ...], str | None]:
    """MetaWear boards advertising nearby, and the reason if no scan was possible."""
    try:
        heard = await scanner.scan(timeout_s)
    except DeviceError as err:
        return (), str(err)
    boards = sorted((a for a in heard if a.is_metawear), key=lambda a: -(a.rssi_dbm or -999))
    return tuple([await read_board(scanner, a, timeout_s) for a in boards]), None


# --- the whole scan ----------------------------------------------------------------------


async def scan(options: ScanOptions, scanner: BleScanner | None,
               comports: Iterable[Any] | None = None) -> ScanReport:
    """Probe every port (one worker thread each in turn), then listen for bracelets.

    ``scanner`` None skips Bluetooth.
    """
    ports = serial_ports(options.extra_ports, comports)
    reports = [await asyncio.to_thread(probe_port, p, options) for p in ports]
    if scanner is None:
        return ScanReport(tuple(reports), (), None, bluetooth_skipped=True)
    boards, ble_error = await scan_metawear(scanner, options.ble_timeout_s)
    return ScanReport(tuple(reports), boards, ble_error)


# --- what the findings mean for the configuration -------------------------------------


def port_config_path(port: SerialPort) -> str:
    """The path to write into the config: the udev name when it points at this device."""
    name = port.udev_name
    if name is not None and os.path.realpath(name) == port.device:
        return name
    return port.path


def servo_keys(report: PortReport) -> dict[str, Any]:
    """Config keys a bus of servos fills: the two lowest IDs of one model are pan, tilt."""
    groups: dict[tuple[str, int], list[DynamixelServo]] = {}
    for s in report.dynamixel:
        if s.profile is not None:
            groups.setdefault((s.profile, s.baud), []).append(s)
    if not groups:
        return {}
    (profile, baud), servos = max(groups.items(), key=lambda kv: len(kv[1]))
    ids = sorted({s.id for s in servos})
    keys: dict[str, Any] = {
        "servos.backend": "dynamixel",
        "servos.port": port_config_path(report.port),
        "servos.profile": profile,
        "servos.baud": baud,
        "turret.servo": "ax12" if profile == "ax12" else "mx64",
        "servos.pan.id": ids[0],
    }
    if len(ids) > 1:
        keys["servos.tilt.id"] = ids[1]
    return keys


def kobuki_keys(report: PortReport) -> dict[str, Any]:
    """Config keys a Kobuki fills."""
    if report.kobuki is None:
        return {}
    return {"mobile_base.backend": "kobuki", "mobile_base.port": port_config_path(report.port)}


def board_keys(board: BoardReport) -> dict[str, Any]:
    """Config keys a bracelet fills."""
    keys: dict[str, Any] = {"imu.backend": "metawear", "imu.address": board.address}
    if board.name:
        keys["imu.name"] = board.name
    return keys


def config_keys(report: ScanReport) -> dict[str, Any]:
    """Every key the scan can fill: the first servo bus, Kobuki and (strongest) bracelet."""
    keys: dict[str, Any] = {}
    for pr in report.ports:
        if "servos.port" not in keys:
            keys.update(servo_keys(pr))
        if "mobile_base.port" not in keys:
            keys.update(kobuki_keys(pr))
    if report.metawear:
        keys.update(board_keys(report.metawear[0]))
    return keys


def report_json(report: ScanReport) -> dict[str, Any]:
    """The ``devices scan --json`` object (only JSON types, no NaN)."""

    def port(pr: PortReport) -> dict[str, Any]:
        p = pr.port
        return {
            "path": p.path, "device": p.device, "kind": p.kind.value, "adapter": p.adapter,
            "vid": f"{p.vid:04x}" if p.vid is not None else None,
            "pid": f"{p.pid:04x}" if p.pid is not None else None,
            "serial_number": p.serial_number, "description": p.description,
            "manufacturer": p.manufacturer, "udev_name": p.udev_name,
            "dynamixel": [{"id": s.id, "model_number": s.model_number, "model": s.model,
                           "firmware": s.firmware, "protocol": s.protocol, "baud": s.baud,
                           "profile": s.profile} for s in pr.dynamixel],
            "kobuki": None if pr.kobuki is None else {
                "firmware": pr.kobuki.firmware, "hardware": pr.kobuki.hardware,
                "udid": pr.kobuki.udid},
            "error": pr.error,
            "config": {**servo_keys(pr), **kobuki_keys(pr)},
        }

    return {
        "ports": [port(pr) for pr in report.ports],
        "metawear": [{"address": b.address, "name": b.name, "rssi": b.rssi_dbm,
                      "model": b.model, "firmware": b.firmware, "error": b.error,
                      "config": board_keys(b)} for b in report.metawear],
        "bluetooth": {"available": report.bluetooth_error is None
                      and not report.bluetooth_skipped,
                      "skipped": report.bluetooth_skipped, "error": report.bluetooth_error},
        "config": config_keys(report),
    }
