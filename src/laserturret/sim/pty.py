"""A pseudo-terminal for byte-level device simulators (reference section 10).

The simulator owns the master side; clients (pyserial, the vendor SDK, a terminal tool)
open the slave side by its path, or by a stable symlink (``link``) that survives
unplug/replug of the simulated adapter.

Three rules learnt the hard way:

* The slave is put in raw mode at once: in cooked mode the line discipline eats or
  rewrites binary bytes (0x03 became INTR and echoed "^C"; CR/LF and XON/XOFF too).
* The simulator keeps its own slave fd open for its whole life: once every slave fd is
  closed, reading the master fails with EIO.
* The master is non-blocking and is served from the event loop (``add_reader``), never
  read with a blocking call. A blocking read or write on the master deadlocks as soon as
  the client blocks too, for example a vendor SDK that busy-waits for a reply on the
  same thread as the simulator: run blocking clients in a worker thread, or run the
  simulator's loop in its own thread (see :class:`~laserturret.sim.servo_bus.SimServoBus`).
  Writes that do not fit in the pty buffer are dropped and counted, like bytes on a
  bus nobody reads.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import os
import tty
from collections.abc import Callable
from pathlib import Path
from types import TracebackType

from laserturret.errors import DeviceError

# Bytes taken from the master per read call; larger than any burst a client writes.
READ_CHUNK = 4096


class Pty:
    """An open pseudo-terminal pair with an optional symlink to the slave.

    Args:
        link: path of a symlink to create pointing at the slave (replaced if it is a
            stale symlink; an existing regular file there is an error).
    """

    def __init__(self, link: str | os.PathLike[str] | None = None) -> None:
        self.master_fd, self.slave_fd = os.openpty()
        try:
            tty.setraw(self.slave_fd)
            os.set_blocking(self.master_fd, False)
            self.slave_name = os.ttyname(self.slave_fd)
            self.link = Path(link) if link is not None else None
            if self.link is not None:
                self._make_link(self.link)
        except BaseException:
            os.close(self.master_fd)
            os.close(self.slave_fd)
            raise
        self.tx_dropped = 0
        self._loop: asyncio.AbstractEventLoop | None = None
        self._closed = False

    def _make_link(self, link: Path) -> None:
        if link.exists() and not link.is_symlink():
            raise DeviceError(f"{link} exists and is not a symlink; refusing to replace it")
        tmp = link.with_name(f".{link.name}.{os.getpid()}.tmp")
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        os.symlink(self.slave_name, tmp)
        os.replace(tmp, link)

    @property
    def path(self) -> str:
        """What a client opens: the symlink if there is one, else the slave device."""
        return str(self.link) if self.link is not None else self.slave_name

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has run."""
        return self._closed

    def read(self) -> bytes:
        """Bytes the client wrote, without blocking (``b""`` if none)."""
        try:
            return os.read(self.master_fd, READ_CHUNK)
        except BlockingIOError:
            return b""
        except OSError as err:
            if err.errno == errno.EIO:
                return b""
            raise

    def write(self, data: bytes) -> int:
        """Send bytes to the client without blocking; what does not fit is dropped."""
        if self._closed:
            self.tx_dropped += len(data)
            return 0
        try:
            n = os.write(self.master_fd, data)
        except BlockingIOError:
            n = 0
        self.tx_dropped += len(data) - n
        return n

    def add_reader(self, loop: asyncio.AbstractEventLoop,
                   on_bytes: Callable[[bytes], None]) -> None:
        """Call ``on_bytes`` on ``loop`` whenever the client has written something."""

        def _ready() -> None:
            data = self.read()
            if data:
                on_bytes(data)

        loop.add_reader(self.master_fd, _ready)
        self._loop = loop

    def remove_reader(self) -> None:
        """Stop the callback installed by :meth:`add_reader`."""
        if self._loop is not None:
            self._loop.remove_reader(self.master_fd)
            self._loop = None

    def close(self) -> None:
        """Remove the symlink (if still ours), stop reading, close both fds."""
        if self._closed:
            return
        self._closed = True
        self.remove_reader()
        if self.link is not None and self.link.is_symlink():
            with contextlib.suppress(OSError):
                if os.readlink(self.link) == self.slave_name:
                    self.link.unlink()
        os.close(self.slave_fd)
        os.close(self.master_fd)

    def __enter__(self) -> Pty:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
