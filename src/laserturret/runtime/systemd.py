"""systemd readiness and watchdog over ``$NOTIFY_SOCKET`` (sd_notify, without libsystemd).

The protocol is one datagram per state change on a Unix socket whose path systemd puts
in ``NOTIFY_SOCKET`` (a leading ``@`` means the abstract namespace). ``READY=1`` once
the devices are up; ``WATCHDOG=1`` from the tick at least every half of
``WATCHDOG_USEC``, so a stalled loop gets the service restarted; ``STOPPING=1`` on
shutdown. Without ``NOTIFY_SOCKET`` (a terminal, a test) every call is a no-op.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Mapping

from laserturret.log import get_logger

_LOG = get_logger("runtime.systemd")


class Notifier:
    """Sends sd_notify messages; never raises (a lost socket only logs once)."""

    def __init__(self, environ: Mapping[str, str] | None = None) -> None:
        env = os.environ if environ is None else environ
        path = env.get("NOTIFY_SOCKET", "")
        self._address = ("\0" + path[1:]) if path.startswith("@") else path
        self._sock: socket.socket | None = None
        usec = env.get("WATCHDOG_USEC", "")
        watchdog_pid = env.get("WATCHDOG_PID", "")
        mine = not watchdog_pid or watchdog_pid == str(os.getpid())
        #: Feed the watchdog this often (a quarter of WATCHDOG_USEC: twice per the half
        #: period systemd asks for, so one late tick never misses it), or None.
        self.watchdog_period_ns: int | None = (
            int(usec) * 1000 // 4 if usec.isdigit() and int(usec) > 0 and mine else None)
        self._last_feed_ns: int | None = None
        self._failed = False
        if self._address:
            self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)

    @property
    def enabled(self) -> bool:
        """Whether a service manager listens."""
        return self._sock is not None

    def send(self, message: str) -> None:
        """One datagram (``KEY=VALUE`` lines)."""
        if self._sock is None:
            return
        try:
            self._sock.sendto(message.encode(), self._address)
        except OSError as err:
            if not self._failed:
                _LOG.warning("systemd notify failed", error=str(err))
                self._failed = True

    def ready(self) -> None:
        """The devices are up."""
        self.send("READY=1")

    def stopping(self) -> None:
        """Shutdown has begun."""
        self.send("STOPPING=1")

    def status(self, text: str) -> None:
        """A one-line status for ``systemctl status``."""
        self.send(f"STATUS={text}")

    def feed(self, now_ns: int) -> None:
        """Called every tick: pets the watchdog once per quarter period."""
        period = self.watchdog_period_ns
        if period is None:
            return
        if self._last_feed_ns is None or now_ns - self._last_feed_ns >= period:
            self._last_feed_ns = now_ns
            self.send("WATCHDOG=1")

    def close(self) -> None:
        """Release the socket."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None
