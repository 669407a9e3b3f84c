"""Configuration of the turret servo bus."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from laserturret.config._model import Section


class ServosConfig(Section):
    """The Dynamixel bus that drives pan (first id) and tilt (second id)."""

    backend: Literal["sim", "dynamixel"] = "sim"
    port: str = Field("/dev/ttyUSB0", description="serial adapter (ignored by the sim)")
    profile: Literal["ax12", "mx64-p1", "mx64-p2"] = "mx64-p2"
    pan_id: int = Field(1, ge=0, le=252)
    tilt_id: int = Field(2, ge=0, le=252)
