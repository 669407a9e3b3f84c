"""Reading back the bit rate a client set on a pty (standard and arbitrary rates)."""

from __future__ import annotations

import os

import pytest
import serial

from laserturret.sim.line_speed import line_baud_bps
from laserturret.sim.pty import Pty


@pytest.mark.parametrize("baud", [9600, 57600, 115200, 1_000_000, 250_000, 4_500_000])
def test_the_rate_pyserial_set_is_read_back(baud: int) -> None:
    with Pty() as pty, serial.Serial(pty.path, baud):
        assert line_baud_bps(pty.master_fd) == baud


def test_not_a_tty_gives_none() -> None:
    r, w = os.pipe()
    try:
        assert line_baud_bps(r) is None
    finally:
        os.close(r)
        os.close(w)
