"""BleakBleScanner: bleak's discovery mapped to advertisements; no adapter is a clear error."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import pytest
from bleak.exc import BleakError

from laserturret.devices.metawear import transport
from laserturret.devices.metawear.codec import METAWEAR_SERVICE
from laserturret.devices.metawear.transport import BleakBleScanner
from laserturret.errors import DeviceNotFoundError


def _scanner() -> BleakBleScanner:
    return BleakBleScanner(adapter="hci1", connect_timeout_s=1.0, op_timeout_s=1.0)


@pytest.mark.parametrize("error", [FileNotFoundError(2, "No such file or directory"),
                                   BleakError("No Bluetooth adapters found.")])
async def test_no_adapter_is_device_not_found(monkeypatch: pytest.MonkeyPatch,
                                              error: Exception) -> None:
    async def discover(**_kw: Any) -> Any:
        raise error

    monkeypatch.setattr(transport.BleakScanner, "discover", discover)
    with pytest.raises(DeviceNotFoundError, match="no usable Bluetooth adapter"):
        await _scanner().scan(0.1)


async def test_discovery_becomes_advertisements(monkeypatch: pytest.MonkeyPatch) -> None:
    seen: dict[str, Any] = {}

    async def discover(**kw: Any) -> Any:
        seen.update(kw)
        dev = SimpleNamespace(address="C8:4B:AA:00:00:01", name="MetaWear")
        adv = SimpleNamespace(local_name=None, rssi=-52, service_uuids=[METAWEAR_SERVICE])
        return {"C8:4B:AA:00:00:01": (dev, adv)}

    monkeypatch.setattr(transport.BleakScanner, "discover", discover)
    (adv,) = await _scanner().scan(0.5)
    assert (adv.address, adv.name, adv.rssi_dbm, adv.is_metawear) == (
        "C8:4B:AA:00:00:01", "MetaWear", -52, True)
    assert seen == {"timeout": 0.5, "return_adv": True, "bluez": {"adapter": "hci1"}}
