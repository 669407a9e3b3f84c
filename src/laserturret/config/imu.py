"""Configuration of the wrist IMU."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from laserturret.config._model import Section


class ImuConfig(Section):
    """The MetaMotionR bracelet."""

    backend: Literal["sim", "metawear"] = "sim"
    address: str | None = Field(None, description="BLE address; None = find by name")
    name: str = "MetaWear"
