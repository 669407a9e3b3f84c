"""The ``kobuki`` laser backend: the diode on one of the Kobuki's digital outputs."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from laserturret.devices.kobuki.driver import KobukiDriver
from laserturret.errors import ConfigError

if TYPE_CHECKING:
    from laserturret.config.laser import LaserConfig


class KobukiOutputLaser:
    """Switches digital output ``laser.kobuki_output`` of the Kobuki (0..3).

    Raises:
        ConfigError: the mobile base is not a Kobuki.
    """

    def __init__(self, config: LaserConfig, *, base: object | None = None, **_: Any) -> None:
        if not isinstance(base, KobukiDriver):
            raise ConfigError("laser.backend: 'kobuki' needs mobile_base.backend 'kobuki' or "
                              "'sim' (a Kobuki)")
        self.config = config
        self._base = base
        self._on = False

    @property
    def switchable(self) -> bool:
        """Yes."""
        return True

    @property
    def is_on(self) -> bool:
        """The last state sent while the link was up."""
        return self._on and self._base.connected

    async def start(self) -> None:
        """The base is started by the daemon first; switch the output off."""
        self.set(False)

    def set(self, on: bool) -> None:
        """Set the output (sent only when it changes or after a reconnect)."""
        self._on = self._base.set_digital_output(self.config.kobuki_output, on) and on

    async def close(self) -> None:
        """Output off."""
        self.set(False)
