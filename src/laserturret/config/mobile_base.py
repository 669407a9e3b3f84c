"""Configuration of the mobile base."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from laserturret.config._model import Section


class MobileBaseConfig(Section):
    """The Kobuki base."""

    backend: Literal["sim", "kobuki"] = "sim"
    port: str = Field("/dev/kobuki", description="serial port (ignored by the sim)")
