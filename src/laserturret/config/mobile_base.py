"""Configuration of the mobile base: driver limits, safety, controllers, simulator."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from laserturret.config._model import Section

Segment = tuple[float, float, float, float]


class GoalControlConfig(Section):
    """Go-to-goal and trajectory following (thesis listings B.13/B.14, improved).

    The gains default to the thesis' plain PID (P = 1 on distance, P = 2 on heading).
    """

    linear_kp: float = Field(1.0, ge=0.0, description="1/s, on the distance to the goal")
    linear_ki: float = Field(0.0, ge=0.0)
    linear_kd: float = Field(0.0, ge=0.0)
    angular_kp: float = Field(2.0, ge=0.0, description="1/s, on the heading error")
    angular_ki: float = Field(0.0, ge=0.0)
    angular_kd: float = Field(0.0, ge=0.0)
    tolerance_m: float = Field(
        0.03, gt=0.0, le=2.0, description="goal reached within this (the thesis: 0.2)"
    )
    waypoint_tolerance_m: float = Field(
        0.1, gt=0.0, le=2.0, description="intermediate trajectory point passed within this"
    )
    turn_in_place_rad: float = Field(
        1.6, gt=0.0, le=3.2, description="heading error above which the base turns on the spot"
    )
    decel_mps2: float = Field(
        0.25, gt=0.0, description="planned deceleration onto the final goal point"
    )
    min_speed_mps: float = Field(
        0.02, ge=0.0, description="slowest forward speed short of the goal"
    )


class SimWorldConfig(Section):
    """The simulated floor: walls (segments) and drops (rectangles with no floor)."""

    walls_m: tuple[Segment, ...] = Field(
        ((-4.0, -4.0, 4.0, -4.0), (4.0, -4.0, 4.0, 4.0), (4.0, 4.0, -4.0, 4.0),
         (-4.0, 4.0, -4.0, -4.0)),
        description="each x0, y0, x1, y1 in the world frame",
    )
    drops_m: tuple[Segment, ...] = Field(
        ((3.0, -4.0, 4.0, -2.5),),
        description="each x_min, y_min, x_max, y_max: a stairwell with no floor",
    )

    @model_validator(mode="after")
    def _drops_ordered(self) -> SimWorldConfig:
        for x0, y0, x1, y1 in self.drops_m:
            if x0 >= x1 or y0 >= y1:
                raise ValueError("drops_m rectangles need x_min < x_max and y_min < y_max")
        return self


class KobukiSimConfig(Section):
    """The simulated Kobuki (``laserturret sim kobuki`` and ``backend = "sim"``)."""

    accel_mps2: float = Field(1.0, gt=0.0, description="wheel acceleration limit")
    start_pose: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="x_m, y_m, yaw_rad in the world frame"
    )
    start_timestamp_ms: int = Field(
        0, ge=0, le=65535, description="firmware clock at power-on (wraps at 65536)"
    )
    start_encoder_ticks: tuple[int, int] = Field(
        (0, 0), description="left, right encoder counters at power-on"
    )
    udid: tuple[int, int, int] = (1795167031, 1379942449, 909329206)
    world: SimWorldConfig = SimWorldConfig()


class MobileBaseConfig(Section):
    """The Kobuki base."""

    backend: Literal["sim", "kobuki", "replay"] = "sim"
    port: str = Field("/dev/kobuki", description="serial port (ignored by the sim)")
    max_speed_mps: float = Field(
        0.14, gt=0.0, le=0.7, description="|v| limit (thesis 0.14; the base can do 0.7)"
    )
    max_omega_radps: float = Field(
        1.0, gt=0.0, le=3.2, description="|omega| limit (thesis 1; the base can do pi)"
    )
    watchdog_s: float = Field(
        0.3, gt=0.0, le=5.0, description="zero velocity when no fresh command came in this time"
    )
    use_gyro_heading: bool = Field(True, description="heading from the gyro, not the encoders")
    # A lost port is reopened soon (a USB glitch), then at most every 2 s.
    reconnect_initial_s: float = Field(0.1, ge=0.0, le=60.0, description="first reopen delay")
    reconnect_max_s: float = Field(2.0, ge=0.0, le=600.0, description="reopen delay cap")
    reconnect_factor: float = Field(2.0, ge=1.0, le=10.0, description="delay growth per failure")
    control: GoalControlConfig = GoalControlConfig()
    sim: KobukiSimConfig = KobukiSimConfig()

    @model_validator(mode="after")
    def _ordered(self) -> MobileBaseConfig:
        if self.reconnect_initial_s > self.reconnect_max_s:
            raise ValueError("reconnect_initial_s must not exceed reconnect_max_s")
        return self
