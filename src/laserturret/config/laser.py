"""Configuration of the laser switch (the diode's power)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from laserturret.config._model import Section


class LaserConfig(Section):
    """How the laser diode is switched.

    ``none``: always powered (the thesis' Arduino 5 V pin); the daemon cannot switch
    the beam off, so when it must be off the turret points the beam straight down at its
    own foot instead. ``kobuki``: one of the Kobuki's four digital outputs (its general
    purpose output command). ``serial``: a microcontroller on a serial line that takes
    ``on_command`` / ``off_command``. ``sim``: the simulated diode.
    """

    backend: Literal["sim", "none", "kobuki", "serial", "replay"] = "sim"
    kobuki_output: int = Field(0, ge=0, le=3, description="Kobuki digital output channel")
    port: str = Field("/dev/laser", description="serial backend: the microcontroller's port")
    baud: int = Field(9600, gt=0, description="serial backend: bit/s")
    on_command: str = Field("L1\n", min_length=1, description="serial backend: beam on")
    off_command: str = Field("L0\n", min_length=1, description="serial backend: beam off")
