"""Pseudo-terminal plumbing for the Kobuki simulator (device side of a serial port).

Pitfalls handled here (reference section 10): the slave is put in raw mode at once
(cooked mode would turn 0x03 into an interrupt and echo bytes back); the simulator
keeps its own slave fd open (with every slave fd closed, master reads fail with EIO);
the master fd is non-blocking and read only from the event loop's reader callback, so
the loop never blocks on a master read or write.
"""

from __future__ import annotations

import contextlib
import os
import tty
from pathlib import Path


class PtyPort:
    """One pseudo-terminal pair, optionally exposed through a symlink ``link``.

    Re-opening after :meth:`close` makes a new pair and re-points the symlink, which is
    how the simulator is unplugged and plugged in again.
    """

    def __init__(self, link: str | Path | None = None) -> None:
        self._link = Path(link) if link is not None else None
        self._master: int | None = None
        self._slave: int | None = None
        self._slave_name = ""

    @property
    def master_fd(self) -> int:
        """The simulator's end (non-blocking)."""
        if self._master is None:
            raise RuntimeError("pty is not open")
        return self._master

    @property
    def is_open(self) -> bool:
        """True between :meth:`open` and :meth:`close`."""
        return self._master is not None

    @property
    def path(self) -> str:
        """What a client opens: the symlink if one was asked for, else the slave device."""
        return str(self._link) if self._link is not None else self._slave_name

    def open(self) -> None:
        """Create the pair (raw, non-blocking master) and point the symlink at it.

        Raises:
            FileExistsError: ``link`` exists and is not a symlink (never overwritten).
        """
        if self._link is not None and self._link.exists() and not self._link.is_symlink():
            raise FileExistsError(f"{self._link} exists and is not a symlink")
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self._slave_name = os.ttyname(slave)
        if self._link is not None:
            # Atomic re-point: a client never sees the link missing.
            tmp = self._link.with_name(self._link.name + ".tmp")
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
            tmp.symlink_to(self._slave_name)
            tmp.replace(self._link)

    def write(self, data: bytes) -> int:
        """Write without blocking; returns the bytes accepted (0 when the buffer is full)."""
        try:
            return os.write(self.master_fd, data)
        except BlockingIOError:
            return 0

    def read(self) -> bytes:
        """Whatever the client wrote so far (``b""`` if nothing)."""
        try:
            return os.read(self.master_fd, 4096)
        except (BlockingIOError, InterruptedError):
            return b""

    def close(self, *, remove_link: bool = False) -> None:
        """Close both ends (clients then see EIO: the port is gone)."""
        for fd in (self._master, self._slave):
            if fd is not None:
                os.close(fd)
        self._master = self._slave = None
        if remove_link and self._link is not None and self._link.is_symlink():
            self._link.unlink()
