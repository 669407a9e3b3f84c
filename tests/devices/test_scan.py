"""devices.scan against the simulators on their ptys: servos, Kobuki, emulated bracelets."""

from __future__ import annotations

import asyncio
import dataclasses
from pathlib import Path
from types import SimpleNamespace

import pytest

from laserturret.devices.dynamixel.profiles import (
    AX12,
    MX64_P1,
    MX64_P2,
    MX64_P2_ON_P1,
    ServoProfile,
)
from laserturret.devices.metawear.codec import METAWEAR_SERVICE
from laserturret.devices.metawear.transport import Advertisement
from laserturret.devices.scan import (
    PortKind,
    ScanOptions,
    classify,
    config_keys,
    probe_port,
    report_json,
    scan,
    scan_metawear,
    serial_ports,
)
from laserturret.errors import DeviceNotFoundError
from laserturret.sim.kobuki import KobukiSim
from laserturret.sim.metawear_board import EmulatedAirwaves, MetaMotionR, ScriptedMotion
from laserturret.sim.pty import Pty
from laserturret.sim.servo_bus import SimServoBus

# A small ID range keeps Protocol 1.0 sweeps short; the extra reply window absorbs a
# busy machine (the simulator shares this process).
FAST = ScanOptions(ids=range(0, 6), reply_extra_ms=150.0, kobuki_listen_s=0.3)


def test_classify_recognises_kobuki_and_the_dynamixel_adapters() -> None:
    assert classify(0x0403, 0x6001, "kobuki_A601DDP6", "iClebo Kobuki")[0] is PortKind.KOBUKI
    assert classify(0x0403, 0x6001, "A1234", "FT232R USB UART")[0] is PortKind.USB_SERIAL
    assert classify(0x0403, 0x6014, "FT4TFSJ2", "USB <-> Serial Converter") == (
        PortKind.DYNAMIXEL_ADAPTER, "ROBOTIS U2D2")
    assert classify(0x16D0, 0x06A7, None, "USB2AX")[1] == "Xevelabs USB2AX"
    assert classify(None, None, None, None)[0] is PortKind.GIVEN


def _info(device: str, vid: int | None, pid: int | None, serial: str | None,
          desc: str) -> SimpleNamespace:
    return SimpleNamespace(device=device, vid=vid, pid=pid, serial_number=serial,
                           description=desc, manufacturer="FTDI")


def test_serial_ports_lists_usb_identities_and_given_paths(tmp_path: Path) -> None:
    ports = serial_ports(
        [str(tmp_path / "extra")],
        comports=[_info("/dev/ttyUSB0", 0x0403, 0x6001, "kobuki_AK02", "Kobuki"),
                  _info("/dev/ttyUSB1", 0x0403, 0x6014, "FT4T", "U2D2"),
                  _info("/dev/ttyS0", None, None, None, "n/a")])
    assert [(p.path, p.kind, p.udev_name) for p in ports] == [
        ("/dev/ttyUSB0", PortKind.KOBUKI, "/dev/kobuki"),
        ("/dev/ttyUSB1", PortKind.DYNAMIXEL_ADAPTER, "/dev/dynamixel"),
        (str(tmp_path / "extra"), PortKind.GIVEN, None)]
    assert not ports[0].probe_dynamixel and not ports[1].probe_kobuki


@pytest.mark.parametrize(("profile", "ids", "baud"), [
    (MX64_P2, (1, 2), 57600), (MX64_P2, (3, 5), 1_000_000), (AX12, (1, 4), 1_000_000),
    (MX64_P1, (2, 3), 57600), (MX64_P2_ON_P1, (1, 2), 1_000_000)])
async def test_scan_finds_the_simulated_servos(tmp_path: Path, profile: ServoProfile,
                                              ids: tuple[int, int], baud: int) -> None:
    async with SimServoBus(profile, ids=ids, link=tmp_path / "dxl", baud_bps=baud) as bus:
        tables = [bytes(s.table) for s in bus.servos]
        report = await scan(dataclasses.replace(FAST, extra_ports=(bus.path,)), None,
                            comports=[])
    (port,) = report.ports
    assert port.kobuki is None and port.error is None
    found = [(s.id, s.model_number, s.protocol, s.baud, s.profile) for s in port.dynamixel]
    assert found == [(i, profile.model_number, profile.protocol, baud, profile.key)
                     for i in ids]
    assert all(s.firmware == profile.firmware_version for s in port.dynamixel)
    keys = config_keys(report)
    assert keys["servos.port"] == str(tmp_path / "dxl")
    assert (keys["servos.profile"], keys["servos.baud"]) == (profile.key, baud)
    assert (keys["servos.pan.id"], keys["servos.tilt.id"]) == ids
    assert [bytes(s.table) for s in bus.servos] == tables  # read-only: nothing written


async def test_a_bus_at_another_baud_is_found_only_there(tmp_path: Path) -> None:
    options = ScanOptions(bauds=(57600,), ids=range(0, 3), reply_extra_ms=150.0)
    async with SimServoBus(AX12, link=tmp_path / "dxl") as bus:
        report = await asyncio.to_thread(probe_port, serial_ports([bus.path], comports=[])[0],
                                         options)
        assert report.dynamixel == () and report.error is None
        assert bus.wrong_baud_bytes > 0


async def test_empty_and_missing_ports(tmp_path: Path) -> None:
    with Pty(tmp_path / "empty") as pty:
        options = dataclasses.replace(FAST, extra_ports=(pty.path, str(tmp_path / "gone")))
        report = await scan(options, None, comports=[])
    empty, gone = report.ports
    assert (empty.dynamixel, empty.kobuki, empty.error) == ((), None, None)
    assert gone.error is not None and "gone" in gone.error
    doc = report_json(report)
    assert doc["ports"][0]["dynamixel"] == [] and doc["ports"][0]["kobuki"] is None
    assert doc["config"] == {} and doc["bluetooth"]["skipped"] is True


async def test_scan_finds_the_simulated_kobuki(tmp_path: Path) -> None:
    sim = KobukiSim(link=tmp_path / "kobuki")
    await sim.start()
    try:
        # Listen long enough for a busy machine: the probe returns as soon as it hears one.
        options = dataclasses.replace(FAST, extra_ports=(sim.path,), kobuki_listen_s=3.0)
        report = await scan(options, None, comports=[])
    finally:
        await sim.close()
    (port,) = report.ports
    assert port.kobuki is not None and port.dynamixel == ()
    assert (port.kobuki.firmware, port.kobuki.hardware) == ("1.2.0", "1.0.4")
    assert port.kobuki.udid == "1795167031-1379942449-909329206"
    assert sim.command.speed_mm_s == 0 and sim.command.radius_mm == 0  # nothing moved
    keys = config_keys(report)
    assert keys == {"mobile_base.backend": "kobuki", "mobile_base.port": str(tmp_path / "kobuki")}


async def test_bracelets_through_the_scan_seam() -> None:
    near = MetaMotionR(ScriptedMotion.still(), address="C8:4B:AA:00:00:02", rssi_dbm=-50)
    far = MetaMotionR(ScriptedMotion.still(), firmware="1.5.0", rssi_dbm=-80)
    away = MetaMotionR(ScriptedMotion.still(), address="C8:4B:AA:00:00:03")
    away.advertising = False
    boards, error = await scan_metawear(EmulatedAirwaves([far, near, away]), 1.0)
    assert error is None
    assert [(b.address, b.name, b.rssi_dbm, b.model, b.firmware) for b in boards] == [
        ("C8:4B:AA:00:00:02", "MetaWear", -50, "5", "1.7.3"),
        ("C8:4B:AA:00:00:01", "MetaWear", -80, "5", "1.5.0")]
    assert not near.linked and not far.linked  # connections closed again
    assert near.writes == []  # read-only: not a command written


class _NoAdapter:
    async def scan(self, timeout_s: float) -> list[Advertisement]:
        raise DeviceNotFoundError("no usable Bluetooth adapter (FileNotFoundError: ...)")

    def transport_factory(self, address: str) -> object:
        raise AssertionError("no scan, no connection")


async def test_no_bluetooth_adapter_is_a_reason_not_a_crash() -> None:
    boards, error = await scan_metawear(_NoAdapter(), 1.0)  # type: ignore[arg-type]
    assert boards == () and error is not None and "Bluetooth adapter" in error


def test_advertisement_recognises_metawear() -> None:
    assert Advertisement("a", None, -40, (METAWEAR_SERVICE,)).is_metawear
    assert Advertisement("a", "MetaWear", None, ()).is_metawear
    assert not Advertisement("a", "Phone", -40, ()).is_metawear


def test_a_given_link_to_a_usb_port_keeps_its_identity(tmp_path: Path) -> None:
    with Pty() as pty:
        link = tmp_path / "dynamixel"
        link.symlink_to(pty.slave_name)
        (port,) = serial_ports([str(link)], comports=[
            _info(pty.slave_name, 0x0403, 0x6014, "FT4T", "U2D2")])
    assert (port.path, port.kind, port.adapter) == (str(link), PortKind.DYNAMIXEL_ADAPTER,
                                                    "ROBOTIS U2D2")
