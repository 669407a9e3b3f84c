"""BleakTransport without a radio: error mapping and the one-shot disconnect callback."""

from __future__ import annotations

from typing import Any

import pytest
from bleak import BleakScanner

from laserturret.config.imu import ImuConfig
from laserturret.devices.imu import create_imu
from laserturret.devices.metawear import codec
from laserturret.devices.metawear.transport import BleakTransport, bleak_transport_factory
from laserturret.errors import DeviceIOError, DeviceNotFoundError


def transport(lost: list[int], address: str | None = "C8:4B:AA:00:00:01") -> BleakTransport:
    return BleakTransport(
        lambda: lost.append(1), address=address, name="MetaWear", adapter=None,
        scan_timeout_s=0.01, connect_timeout_s=0.01, op_timeout_s=0.01,
    )


async def _nothing(*_args: Any, **_kwargs: Any) -> None:
    return None


@pytest.mark.parametrize(("address", "match"), [("C8:4B:AA:00:00:01", "C8:4B:AA:00:00:01"),
                                                (None, "named 'MetaWear'")])
async def test_no_advertisement_is_device_not_found(
    monkeypatch: pytest.MonkeyPatch, address: str | None, match: str
) -> None:
    monkeypatch.setattr(BleakScanner, "find_device_by_address", _nothing)
    monkeypatch.setattr(BleakScanner, "find_device_by_filter", _nothing)
    with pytest.raises(DeviceNotFoundError, match=match):
        await transport([], address).connect()


async def test_operations_before_connect_raise_device_io_error() -> None:
    t = transport([])
    with pytest.raises(DeviceIOError):
        t.has_service(codec.METAWEAR_SERVICE)
    with pytest.raises(DeviceIOError):
        await t.read(codec.DIS_MODEL_CHAR)
    with pytest.raises(DeviceIOError):
        await t.write(codec.COMMAND_CHAR, codec.led_play(), response=False)
    with pytest.raises(DeviceIOError):
        await t.start_notify(codec.NOTIFY_CHAR, lambda _data: None)
    await t.disconnect()  # idempotent, never raises


def test_link_loss_is_reported_once_and_never_after_disconnect() -> None:
    lost: list[int] = []
    t = transport(lost)
    t._lost(None)  # type: ignore[arg-type]  # what bleak calls on link loss
    t._lost(None)  # type: ignore[arg-type]
    assert lost == [1]


async def test_host_disconnect_is_not_reported_as_loss() -> None:
    lost: list[int] = []
    t = transport(lost)
    await t.disconnect()
    t._lost(None)  # type: ignore[arg-type]
    assert lost == []


def test_factory_makes_a_fresh_transport_each_time() -> None:
    make = bleak_transport_factory(address=None, name="MetaWear", adapter="hci0",
                                   scan_timeout_s=1.0, connect_timeout_s=1.0, op_timeout_s=1.0)
    a, b = make(lambda: None), make(lambda: None)
    assert isinstance(a, BleakTransport) and a is not b


def test_metawear_backend_uses_bleak() -> None:
    imu = create_imu(ImuConfig(backend="metawear", address="C8:4B:AA:00:00:01"))
    assert isinstance(imu._factory(lambda: None), BleakTransport)
