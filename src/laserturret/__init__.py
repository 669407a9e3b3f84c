"""laserturret: pointing-based human-robot interaction with a pan-tilt laser turret.

Conventions that hold in the whole code base:

* SI units everywhere (metres, radians, seconds); the unit is in the name
  (``pan_rad``, ``speed_mps``, ``stamp_ns``) where it is not obvious.
* Quaternions are ``(x, y, z, w)``, scalar last (scipy's default). Devices and
  command-line arguments that use another order convert at the edge.
* Frames: ``base_frame`` is the turret's (x forward, z up, origin on the floor
  under the pan axis); ``human_footprint`` is the user's (origin at the feet,
  x forward, y left, z up).
"""

__version__ = "0.1.0"
