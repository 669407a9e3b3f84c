"""The bit rate a client set on a serial line, read back from the tty (Linux).

A pty has no wire, but it keeps the line settings its client made (pyserial and the
Dynamixel SDK set them with ``tcsetattr``, or the ``TCSETS2`` ioctl for rates without a
``B`` constant). A simulator reads them here to behave as the device would: a servo
only understands bytes sent at its own baud. Both ends of a Linux pty report the
slave's settings.
"""

from __future__ import annotations

import fcntl
import struct
import termios

# struct termios2 (asm-generic/termbits.h): four tcflag_t, c_line, c_cc[19], then
# c_ispeed and c_ospeed; pyserial uses the same layout for arbitrary rates.
_TERMIOS2 = struct.Struct("=4IB19sII")
_TCGETS2 = 0x802C542A
# The cflag speed value meaning "the rate is in c_ospeed" (not in Python's termios).
_BOTHER = 0o010000

_SPEEDS: dict[int, int] = {
    getattr(termios, f"B{rate}"): rate
    for rate in (50, 75, 110, 134, 150, 200, 300, 600, 1200, 1800, 2400, 4800, 9600,
                 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600,
                 1000000, 1152000, 1500000, 2000000, 2500000, 3000000, 3500000, 4000000)
    if hasattr(termios, f"B{rate}")
}


def line_baud_bps(fd: int) -> int | None:
    """The output bit rate set on the tty ``fd``; ``None`` if it cannot be read."""
    try:
        speed = termios.tcgetattr(fd)[5]
    except termios.error:
        return None
    if speed != _BOTHER:
        return _SPEEDS.get(speed)
    try:
        raw = fcntl.ioctl(fd, _TCGETS2, bytes(_TERMIOS2.size))
    except OSError:
        return None
    ospeed: int = _TERMIOS2.unpack(raw)[-1]
    return ospeed
