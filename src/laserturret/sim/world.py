"""A flat simulated floor with walls and drops, and the Kobuki's contact sensors on it.

World frame: x, y in metres on the floor, yaw CCW. Walls are line segments that stop
the robot and press its bumpers; drops are rectangles without floor that its cliff
sensors see and its wheels fall into.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from laserturret.config.mobile_base import SimWorldConfig
from laserturret.devices.mobile_base import Bumper, Cliff, Pose2D, WheelDrop
from laserturret.geometry.frames import wrap_angle

#: Kobuki shell: 351.5 mm diameter.
ROBOT_RADIUS_M = 0.176
#: The bumper switch closes this far before the shell touches: more than one 20 ms step
#: at the top speed (0.7 m/s * 20 ms = 14 mm), so contact is always seen before a stop.
BUMPER_MARGIN_M = 0.015
#: Bumper sectors: centre within this bearing of straight ahead, left/right out to 90 deg.
CENTRE_SECTOR_RAD = math.radians(30.0)
#: Cliff sensors on the front rim: (bearing, radius) of right, centre, left.
CLIFF_SENSORS = ((math.radians(-45.0), 0.15), (0.0, 0.15), (math.radians(45.0), 0.15))
#: Wheel contact points: half the wheelbase to each side.
WHEEL_OFFSET_M = 0.115

Segment = tuple[float, float, float, float]


def _closest_on_segment(px: float, py: float, s: Segment) -> tuple[float, float]:
    x0, y0, x1, y1 = s
    dx, dy = x1 - x0, y1 - y0
    ll = dx * dx + dy * dy
    t = 0.0 if ll == 0.0 else max(0.0, min(1.0, ((px - x0) * dx + (py - y0) * dy) / ll))
    return x0 + t * dx, y0 + t * dy


@dataclass(frozen=True, slots=True)
class World:
    """Walls (segments x0, y0, x1, y1) and drops (x_min, y_min, x_max, y_max)."""

    walls: tuple[Segment, ...] = ()
    drops: tuple[Segment, ...] = ()

    @staticmethod
    def from_config(cfg: SimWorldConfig) -> World:
        """The world a configuration describes."""
        return World(tuple(cfg.walls_m), tuple(cfg.drops_m))

    def wall_distance(self, x_m: float, y_m: float) -> float:
        """Distance from (x, y) to the nearest wall (inf if there is none)."""
        return min((math.dist((x_m, y_m), _closest_on_segment(x_m, y_m, s))
                    for s in self.walls), default=math.inf)

    def blocks(self, old: Pose2D, new: Pose2D) -> bool:
        """True if moving the robot's centre from ``old`` to ``new`` pushes into a wall."""
        d_new = self.wall_distance(new.x_m, new.y_m)
        return d_new < ROBOT_RADIUS_M and d_new < self.wall_distance(old.x_m, old.y_m)

    def bumpers(self, pose: Pose2D) -> Bumper:
        """Bumpers pressed by walls within the margin, by the contact's bearing."""
        pressed = Bumper(0)
        reach = ROBOT_RADIUS_M + BUMPER_MARGIN_M
        for s in self.walls:
            cx, cy = _closest_on_segment(pose.x_m, pose.y_m, s)
            if math.hypot(cx - pose.x_m, cy - pose.y_m) > reach:
                continue
            b = wrap_angle(math.atan2(cy - pose.y_m, cx - pose.x_m) - pose.yaw_rad)
            if abs(b) <= CENTRE_SECTOR_RAD:
                pressed |= Bumper.CENTRE
            elif CENTRE_SECTOR_RAD < b <= math.pi / 2:
                pressed |= Bumper.LEFT
            elif -math.pi / 2 <= b < -CENTRE_SECTOR_RAD:
                pressed |= Bumper.RIGHT
        return pressed

    def has_floor(self, x_m: float, y_m: float) -> bool:
        """False inside a drop."""
        return not any(x0 <= x_m <= x1 and y0 <= y_m <= y1 for x0, y0, x1, y1 in self.drops)

    def _body_point(self, pose: Pose2D, bearing: float, r: float) -> tuple[float, float]:
        a = pose.yaw_rad + bearing
        return pose.x_m + r * math.cos(a), pose.y_m + r * math.sin(a)

    def cliffs(self, pose: Pose2D) -> Cliff:
        """Cliff sensors (right, centre, left) over a drop."""
        seen = Cliff(0)
        for bit, (bearing, r) in zip((Cliff.RIGHT, Cliff.CENTRE, Cliff.LEFT), CLIFF_SENSORS,
                                     strict=True):
            if not self.has_floor(*self._body_point(pose, bearing, r)):
                seen |= bit
        return seen

    def wheel_drops(self, pose: Pose2D) -> WheelDrop:
        """Wheels over a drop."""
        dropped = WheelDrop(0)
        for bit, side in ((WheelDrop.RIGHT, -1.0), (WheelDrop.LEFT, 1.0)):
            if not self.has_floor(*self._body_point(pose, side * math.pi / 2, WHEEL_OFFSET_M)):
                dropped |= bit
        return dropped
