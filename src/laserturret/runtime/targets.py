"""Where things are: the frame tree of a running robot and laser targets held in it.

Frames (all z up, metres; poses are :class:`~laserturret.geometry.frames.Pose4`,
child in parent):

* ``human``: the user's ``human_footprint`` (the frame of the pointing rays).
* ``odom``: the mobile base's odometry frame, reset when relloc starts (listing B.11),
  so that it is the frame of the robot while relloc ran.
* ``robot``: the base's body frame, ``odometry.pose`` in ``odom``.
* ``base_frame``: the turret's (on the floor under the pan axis), ``mount`` in ``robot``.

Relloc estimates ``base_frame`` in ``human`` while the robot stands still; with the
odometry reset at that moment, ``odom`` in ``human`` is ``estimate @ mount^-1`` and
holds while the robot drives. A target is held in the frame where it is fixed (a goal
in ``odom``, the user in ``human``, a drawn shape in ``base_frame``) and mapped into the
turret's current ``base_frame`` every tick, so the dot stays put while the robot moves
(thesis 3.6.2, listing B.3).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from laserturret.devices.mobile_base import Pose2D
from laserturret.geometry.frames import Pose4
from laserturret.geometry.planes import Plane

if TYPE_CHECKING:
    from laserturret.relloc.ray_fix import RayFix

FloatArray = NDArray[np.float64]


class Frame(Enum):
    """A frame a target can be fixed in."""

    BASE = "base_frame"
    ODOM = "odom"
    HUMAN = "human"


@dataclass(frozen=True, slots=True)
class Target:
    """A point the laser should mark, fixed in ``frame`` (metres)."""

    frame: Frame
    point: tuple[float, float, float]

    @staticmethod
    def at(frame: Frame, point: FloatArray | tuple[float, float, float]) -> Target:
        """A target at ``point`` (any 3-sequence)."""
        return Target(frame, (float(point[0]), float(point[1]), float(point[2])))


class NoRelloc(Exception):
    """A target in ``human`` was asked for before any relloc estimate holds."""


def pose_of(p: Pose2D) -> Pose4:
    """A planar pose as a :class:`Pose4`."""
    return Pose4(p.x_m, p.y_m, 0.0, p.yaw_rad)


def transform_plane(pose: Pose4, plane: Plane) -> Plane:
    """``plane`` (given in a child frame) expressed in the parent frame of ``pose``."""
    point = pose.apply(np.asarray(plane.point))
    normal = pose.apply(np.asarray(plane.normal)) - pose.apply(np.zeros(3))
    return Plane.make((float(point[0]), float(point[1]), float(point[2])),
                      (float(normal[0]), float(normal[1]), float(normal[2])))


#: The person of a robot that serves one: today's single bracelet, and every call that
#: names no person.
DEFAULT_PERSON = "human"


class FrameTree:
    """The robot's frames now: the mount, the odometry and one relloc estimate per person.

    One per robot; the daemon updates the odometry every tick and a person's estimate
    after each accepted relloc with them. Each person has their own ``human`` frame
    (their ``human_footprint``), so a robot that several people address keeps one
    ``odom`` in ``human`` per person (keyed by person id); every method that names no
    person means :data:`DEFAULT_PERSON`, which is today's single-person robot.
    """

    def __init__(self, mount: Pose4) -> None:
        self.mount = mount
        self.robot_in_odom = Pose4(0.0, 0.0, 0.0, 0.0)
        self._relloc: dict[str, tuple[Pose4, int]] = {}
        self._ray_fix: dict[str, RayFix] = {}

    @property
    def odom_in_human(self) -> Pose4 | None:
        """``odom`` in the default person's ``human``, or None without an estimate."""
        return self.odom_in_human_of(DEFAULT_PERSON)

    @property
    def estimate_stamp_ns(self) -> int | None:
        """When the default person's estimate was installed, or None."""
        return self.estimate_stamp_ns_of(DEFAULT_PERSON)

    def estimate_stamp_ns_of(self, person: str) -> int | None:
        """When ``person``'s estimate was installed, or None."""
        held = self._relloc.get(person)
        return None if held is None else held[1]

    def odom_in_human_of(self, person: str) -> Pose4 | None:
        """``odom`` in ``person``'s ``human``, or None without an estimate."""
        held = self._relloc.get(person)
        return None if held is None else held[0]

    def people(self) -> dict[str, Pose4]:
        """Every person with an estimate: person -> ``odom`` in their ``human``."""
        return {person: held[0] for person, held in self._relloc.items()}

    def set_odometry(self, pose: Pose2D) -> None:
        """The latest odometry (``robot`` in ``odom``)."""
        self.robot_in_odom = pose_of(pose)

    def set_relloc(self, base_in_human: Pose4, stamp_ns: int,
                   person: str = DEFAULT_PERSON, ray_fix: RayFix | None = None) -> None:
        """An accepted estimate of ``person``: ``base_frame`` where the robot stood at the
        ``odom`` origin (the relloc frame, whether or not the robot has moved since), and
        what it learned of their rays (``ray_fix``: their later rays are
        changed by it while the estimate holds; None: used as they come)."""
        self._relloc[person] = (base_in_human @ self.mount.inverse(), stamp_ns)
        if ray_fix is None:
            self._ray_fix.pop(person, None)
        else:
            self._ray_fix[person] = ray_fix

    def clear_relloc(self, person: str = DEFAULT_PERSON) -> None:
        """Forget ``person``'s estimate (expired, or the person left) and its ray fix."""
        self._relloc.pop(person, None)
        self._ray_fix.pop(person, None)

    def ray_fix_of(self, person: str = DEFAULT_PERSON) -> RayFix | None:
        """How ``person``'s rays are changed before use (their estimate's), or None."""
        return self._ray_fix.get(person)

    @property
    def base_in_odom(self) -> Pose4:
        """The turret's ``base_frame`` in ``odom`` now."""
        return self.robot_in_odom @ self.mount

    def base_in_human(self, person: str = DEFAULT_PERSON) -> Pose4:
        """``base_frame`` in ``person``'s ``human`` now.

        Raises:
            NoRelloc: no estimate of ``person`` holds.
        """
        odom_in_human = self.odom_in_human_of(person)
        if odom_in_human is None:
            raise NoRelloc("no relloc estimate" if person == DEFAULT_PERSON
                           else f"no relloc estimate for {person}")
        return odom_in_human @ self.base_in_odom

    def to_base(self, target: Target) -> FloatArray:
        """``target`` in the turret's current ``base_frame``.

        Raises:
            NoRelloc: a ``human`` target without an estimate.
        """
        p = np.asarray(target.point, dtype=np.float64)
        if target.frame is Frame.BASE:
            return p
        if target.frame is Frame.ODOM:
            return self.base_in_odom.inverse().apply(p)
        return self.base_in_human().inverse().apply(p)

    def to_odom(self, target: Target) -> FloatArray:
        """``target`` in ``odom`` (where a goal for the base is given).

        Raises:
            NoRelloc: a ``human`` target without an estimate.
        """
        p = np.asarray(target.point, dtype=np.float64)
        if target.frame is Frame.ODOM:
            return p
        if target.frame is Frame.BASE:
            return self.base_in_odom.apply(p)
        if self.odom_in_human is None:
            raise NoRelloc("no relloc estimate")
        return self.odom_in_human.inverse().apply(p)
