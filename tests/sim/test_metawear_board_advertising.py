"""The emulated board's advertising and the scan seam over several boards."""

from __future__ import annotations

import pytest

from laserturret.config.imu import ImuConfig
from laserturret.devices.metawear.client import MetaWearImu
from laserturret.devices.metawear.codec import METABOOT_SERVICE, METAWEAR_SERVICE
from laserturret.errors import DeviceNotFoundError
from laserturret.sim.metawear_board import EmulatedAirwaves, MetaMotionR, ScriptedMotion


async def test_a_board_advertises_until_linked_or_out_of_range() -> None:
    board = MetaMotionR(ScriptedMotion.still(), address="C8:4B:AA:00:00:09", rssi_dbm=-71)
    air = EmulatedAirwaves([board])
    (adv,) = await air.scan(1.0)
    assert (adv.address, adv.name, adv.rssi_dbm, adv.service_uuids) == (
        "C8:4B:AA:00:00:09", "MetaWear", -71, (METAWEAR_SERVICE,))
    imu = MetaWearImu(ImuConfig(), air.transport_factory(adv.address))
    await imu.start()
    try:
        assert await air.scan(1.0) == []  # a connected board stops advertising
    finally:
        await imu.close()
    assert len(await air.scan(1.0)) == 1
    board.advertising = False
    assert await air.scan(1.0) == []


async def test_a_bootloader_board_advertises_metaboot() -> None:
    board = MetaMotionR(ScriptedMotion.still(), bootloader=True)
    adv = board.advertisement
    assert adv is not None and adv.service_uuids == (METABOOT_SERVICE,) and adv.is_metawear


def test_no_board_at_an_address() -> None:
    with pytest.raises(DeviceNotFoundError, match="C8:00"):
        EmulatedAirwaves([]).transport_factory("C8:00")
