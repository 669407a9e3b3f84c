"""A robot daemon on the fleet: its one session, its presence token, its ROS 2 node.

The daemon builds a :class:`FleetNode` when ``[fleet] enabled`` and hands it to
``build_devices`` as the device context (a ``fleet`` IMU gets the session and the person
from it). :meth:`open` opens the session before the devices start (an unreachable
endpoint is exit 3, naming it); :meth:`join` declares the robot's presence and starts the
ROS 2 publisher once the robot runs; :meth:`close` undoes both and closes the session,
always (the daemon calls it in ``finally``).
"""

from __future__ import annotations

import asyncio
from typing import TYPE_CHECKING, Any

import zenoh

from laserturret.config.fleet import FleetConfig
from laserturret.fleet import keys
from laserturret.fleet.imu import FleetImu
from laserturret.fleet.ros_publisher import RosPublisher
from laserturret.fleet.scorer import RobotIdentifier
from laserturret.fleet.security import RayGate
from laserturret.fleet.session import open_session
from laserturret.log import get_logger

if TYPE_CHECKING:
    from laserturret.runtime.robot import Robot

_LOG = get_logger("fleet.node")


def _percentile_ms(sorted_ns: list[int], q: float) -> float | None:
    """The ``q`` quantile (nearest rank) of sorted nanoseconds, in ms, or None."""
    if not sorted_ns:
        return None
    return round(sorted_ns[min(len(sorted_ns) - 1, int(q * len(sorted_ns)))] / 1e6, 3)


class FleetNode:
    """One robot daemon's share of the fleet (see the module docstring)."""

    def __init__(self, config: FleetConfig) -> None:
        self.config = config
        self.session: zenoh.Session | None = None
        self.imu: FleetImu | None = None
        self.ros: RosPublisher | None = None
        self._token: Any = None
        #: Identification (``[fleet] identify``): drawing, scoring, selections.
        self.identifier: RobotIdentifier | None = None
        self._selected: str | None = None
        #: The robot joined (:meth:`join`): its estimate is cleared when the owner changes.
        self._robot: Robot | None = None
        #: ROS 2 samples published (kept after :meth:`close`, for the summary).
        self.ros_published = 0
        #: Enrolled: only rays over a link authenticated as their person are used.
        self.gate: RayGate | None = None

    def attach(self, device: object) -> None:
        """Give a ``fleet`` IMU the session (opened later) and the person it follows."""
        if isinstance(device, FleetImu):
            self.imu = device

    @property
    def owner(self) -> str | None:
        """The person this robot belongs to: with identification, the one who selected
        it (None until then); else the person its ``fleet`` IMU follows, or None."""
        if self.config.identify:
            return self._selected
        return self.config.person_id if self.imu is not None else None

    def _on_owner(self, person: str | None) -> None:
        """A new owner: the new token first, then the old one goes (a person who looks
        in between sees the robot, never a gap)."""
        self._selected = person
        if self.session is None:
            return
        if person is not None and self.imu is not None:
            if person != self.imu.person and self._robot is not None:
                # The estimate (and ray fix) under the default person came from the
                # rays of the person followed until now: the new owner's rays would go
                # through the last person's frame. Theirs comes from their own relloc.
                self._robot.frames.clear_relloc()
                _LOG.info("relloc estimate cleared: new owner", person=person,
                          was=self.imu.person)
            self.imu.follow(person)  # the robot is theirs: their arm steers it now
        old = self._token
        self._token = self.session.liveliness().declare_token(
            keys.robot_token(self.config.robot_id, person))
        if old is not None:
            old.undeclare()

    async def open(self) -> None:
        """Open the session (in a worker thread: Zenoh waits for its endpoints).

        Raises:
            EndpointUnreachableError: no connect endpoint answered (names them).
            ConfigError: a loopback-only process was configured to leave 127.0.0.0/8.
        """
        self.session = await asyncio.to_thread(open_session, self.config)
        if self.config.security == "enrolled":
            self.gate = RayGate(self.session)
        if self.imu is not None:
            self.imu.attach_fleet(self.session, self.config.person_id, self.gate)

    def join(self, robot: Robot) -> RosPublisher | None:
        """Declare the robot present; publish it to ROS 2 when ``[fleet] ros``. Returns
        the publisher, for the daemon to add as a robot observer."""
        if self.session is None:
            raise RuntimeError("FleetNode.join before open")
        self._robot = robot
        token = keys.robot_token(self.config.robot_id, self.owner)
        self._token = self.session.liveliness().declare_token(token)
        _LOG.info("fleet joined", robot=self.config.robot_id, owner=self.owner)
        if self.config.identify:
            self.identifier = RobotIdentifier(self.session, robot, self.config,
                                              self._on_owner, gate=self.gate)
        if self.config.ros:
            self.ros = RosPublisher(self.session, robot, robot_id=self.config.robot_id,
                                    domain=self.config.ros_domain,
                                    rate_hz=self.config.ros_rate_hz,
                                    person_of_default=self.config.person_id)
        return self.ros

    def figures(self) -> dict[str, Any]:
        """What the run summary says of the fleet: the ids, what went to ROS 2, and the
        followed person's rays (received, dropped, latency from their host's stamp)."""
        out: dict[str, Any] = {"robot_id": self.config.robot_id, "owner": self.owner,
                               "ros_published": self.ros_published if self.ros is None
                               else self.ros.published}
        out["security"] = self.config.security
        if self.gate is not None:
            out["rays_refused"] = self.gate.refused
            out["authenticated_peers"] = sorted(self.gate.seen)
        if self.identifier is not None:
            out["identification"] = self.identifier.figures()
        imu = self.imu
        if imu is not None:
            lat = sorted(imu.latency_ns)
            out.update({
                "rays": imu.rays.received,
                "rays_dropped": imu.rays.dropped_total + imu.buttons.dropped_total,
                "ray_latency_p50_ms": _percentile_ms(lat, 0.50),
                "ray_latency_p99_ms": _percentile_ms(lat, 0.99),
            })
        return out

    def close(self) -> None:
        """Leave: ROS node and presence undeclared, the session closed."""
        try:
            if self.identifier is not None:
                self.identifier.close()
            if self.ros is not None:
                self.ros_published = self.ros.published
                self.ros.close()
                self.ros = None
            if self._token is not None:
                self._token.undeclare()
                self._token = None
            if self.gate is not None:
                self.gate.close()
        finally:
            if self.session is not None:
                self.session.close()  # type: ignore[no-untyped-call]
                self.session = None
