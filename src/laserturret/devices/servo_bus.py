"""The servo-bus role: what the 50 Hz daemon calls to move the pan-tilt turret.

Contract (every backend):

* Angles are joint angles in radians in the turret's joint convention: ``pan_rad`` about
  +z of ``base_frame``; ``tilt_rad`` 0 = beam straight down, pi/2 = horizontal (as in
  :mod:`laserturret.geometry`). The calibration in ``[servos.pan]``/``[servos.tilt]``
  (zero offset and direction) maps them to servo ticks; nothing else sees ticks.
* :meth:`ServoBus.start` (async) opens the port and configures both servos with
  acknowledged, read-back-verified writes in a worker thread; it raises
  :class:`~laserturret.errors.DeviceNotFoundError` (no port),
  :class:`~laserturret.errors.DeviceInitError` (wrong model, refused write; the message
  names the servo, the register and what came back) or
  :class:`~laserturret.errors.DeviceTimeoutError`.
* :meth:`ServoBus.command` is called once per tick (50 Hz, any rate up to several
  hundred Hz) on the event loop. It never blocks and never raises: it clamps to the soft
  limits (counted, never sent outside them), refuses non-finite angles, and hands the
  goal to the worker, which sends both goals in one SyncWrite that nothing answers. A
  newer command replaces one not yet sent (counted as superseded). ``stamp_ns`` is the
  ``time.monotonic_ns()`` the tick meant the command for; it measures lateness.
* :meth:`ServoBus.status` is a cheap snapshot: state, counters, and the last health
  read-back per joint (position, temperature, voltage, load) taken at a low rate.
* If the adapter disappears the backend reopens it with backoff
  (:mod:`laserturret.devices.reconnect`, ``servos.reconnect_*``) and configures the
  servos again; commands meanwhile are dropped (counted). Errors never reach the loop.
* :attr:`ServoBusStatus.state` is a :class:`~laserturret.devices.link.LinkState`
  (the vocabulary every device role shares): ``STREAMING`` accepts commands,
  ``RECONNECTING`` drops them, ``FAILED`` is a start-up that did not complete.
* :meth:`ServoBus.close` (async) parks the joints, turns torque off and releases the
  port and the thread; it does not raise for bus errors (they are logged).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from laserturret.config.servos import ServosConfig
from laserturret.devices.backends import resolve_backend
from laserturret.devices.link import LinkState

__all__ = ["BACKENDS", "BusState", "CommandResult", "JointHealth", "LinkState", "ServoBus",
           "ServoBusStatus", "create_servo_bus"]

#: The former name of the servo bus's states: the shared vocabulary, same members.
BusState = LinkState


@dataclass(frozen=True, slots=True)
class JointHealth:
    """One read-back of a joint.

    ``position_rad`` is the joint angle (joint convention); ``load_fraction`` is signed,
    -1..1 of the servo's maximum torque (2.0 firmware: of its current limit).
    """

    position_rad: float
    temperature_c: float
    voltage_v: float
    load_fraction: float
    stamp_ns: int


@dataclass(frozen=True, slots=True)
class CommandResult:
    """What :meth:`ServoBus.command` did with a command.

    ``pan_rad``/``tilt_rad`` are the angles that will be sent (after clamping);
    ``accepted`` is False for a non-finite angle or a bus that is not streaming.
    """

    accepted: bool
    clamped: bool
    pan_rad: float
    tilt_rad: float


@dataclass(frozen=True, slots=True)
class ServoBusStatus:
    """Snapshot of a servo bus (counters since start)."""

    state: LinkState
    commands: int
    sent: int
    superseded: int
    late: int
    clamped: int
    rejected: int
    dropped: int
    last_sent_stamp_ns: int | None
    pan: JointHealth | None
    tilt: JointHealth | None
    health_reads: int
    health_failures: int
    reconnects: int
    last_error: str | None


@runtime_checkable
class ServoBus(Protocol):
    """The pan-tilt servo bus (see the module docstring for the full contract)."""

    async def start(self) -> None:
        """Open and configure; raises DeviceNotFoundError/DeviceInitError/DeviceTimeoutError."""
        ...

    def command(self, pan_rad: float, tilt_rad: float, stamp_ns: int) -> CommandResult:
        """Queue both goals for the next SyncWrite; non-blocking, never raises."""
        ...

    def status(self) -> ServoBusStatus:
        """A snapshot of state, counters and health."""
        ...

    async def close(self) -> None:
        """Park, torque off, release port and thread."""
        ...


#: Hardware backends: name -> "module:class" (the composition root adds ``sim``).
BACKENDS: dict[str, str] = {
    "dynamixel": "laserturret.devices.dynamixel.driver:DynamixelServoBus",
}


def create_servo_bus(config: ServosConfig, backends: Mapping[str, str] = BACKENDS) -> ServoBus:
    """The backend named by ``config.backend``, not started yet.

    Raises:
        ConfigError: no backend of that name in ``backends``.
    """
    cls = resolve_backend("servos.backend", config.backend, backends)
    bus: ServoBus = cls(config)
    return bus
