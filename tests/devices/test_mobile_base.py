"""The mobile-base role: the backend is chosen by the config string."""

from __future__ import annotations

import pytest

from laserturret.config.mobile_base import MobileBaseConfig
from laserturret.devices.kobuki.driver import KobukiDriver
from laserturret.devices.mobile_base import SAFETY_CLEAR, MobileBase, create_mobile_base
from laserturret.errors import ConfigError
from laserturret.runtime.compose import build_mobile_base
from laserturret.runtime.simulated import SimulatedKobukiBase


def test_backend_kobuki_is_the_driver_on_the_port() -> None:
    base = create_mobile_base(MobileBaseConfig(backend="kobuki", port="/dev/ttyX"))
    assert type(base) is KobukiDriver and base.port == "/dev/ttyX"
    assert isinstance(base, MobileBase)
    assert base.safety == SAFETY_CLEAR and not base.connected and base.odometry is None


def test_backend_sim_is_the_driver_on_a_simulator() -> None:
    base = build_mobile_base(MobileBaseConfig(backend="sim"))
    assert isinstance(base, SimulatedKobukiBase) and isinstance(base, MobileBase)


def test_sim_is_not_a_devices_backend() -> None:
    # devices/ never imports sim/: the simulated composite comes from the composition root.
    with pytest.raises(ConfigError, match=r"mobile_base\.backend: unknown backend 'sim'"):
        create_mobile_base(MobileBaseConfig(backend="sim"))
