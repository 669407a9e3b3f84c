"""Configuration of the turret servo bus."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from laserturret.config._model import Section


class JointConfig(Section):
    """One joint: which servo, its calibration and its soft limits.

    Joint angles follow the turret geometry (pan about +z, tilt 0 = beam straight down).
    The servo angle measured from its centre tick is
    ``zero_offset_deg + direction * joint_angle``; listing B.5 flips the tilt joint.
    """

    id: int = Field(1, ge=0, le=252, description="Dynamixel ID")
    zero_offset_deg: float = Field(0.0, ge=-180.0, le=180.0,
                                   description="servo angle (from centre) at joint angle 0")
    direction: Literal[1, -1] = Field(1, description="+1 or -1: servo sense vs joint sense")
    min_deg: float = Field(-145.0, ge=-360.0, le=360.0, description="soft limit, joint angle")
    max_deg: float = Field(145.0, ge=-360.0, le=360.0, description="soft limit, joint angle")
    park_deg: float = Field(0.0, ge=-360.0, le=360.0, description="joint angle when closing")

    @model_validator(mode="after")
    def _limits_ordered(self) -> JointConfig:
        if self.min_deg >= self.max_deg:
            raise ValueError("min_deg must be below max_deg")
        if not self.min_deg <= self.park_deg <= self.max_deg:
            raise ValueError("park_deg must lie within [min_deg, max_deg]")
        return self


def _default_tilt() -> JointConfig:
    return JointConfig(id=2, zero_offset_deg=90.0, direction=-1, min_deg=0.0, max_deg=88.0,
                       park_deg=0.0)


class ServosConfig(Section):
    """The Dynamixel bus that drives the pan and tilt joints.

    ``backend = "sim"`` runs the byte-level simulator on a private pty and the same
    driver on it; ``"dynamixel"`` opens ``port``. Gains are raw register values and
    ``None`` keeps what the servo has (AX: compliance; MX: PID, see reference 7.2/8.2).
    """

    backend: Literal["sim", "dynamixel", "replay"] = "sim"
    port: str = Field("/dev/dynamixel", description="serial adapter (ignored by the sim)")
    profile: Literal["ax12", "mx64-p1", "mx64-p2", "mx64-p2-p1"] = Field(
        "mx64-p2", description="mx64-p2-p1: 2.0 firmware speaking Protocol 1.0")
    baud: int = Field(0, ge=0, le=4_500_000, description="bit/s; 0 = the profile's default")
    pan: JointConfig = JointConfig()
    tilt: JointConfig = Field(default_factory=_default_tilt)
    return_delay_us: int = Field(0, ge=0, le=508, description="servo reply delay, 2 us steps")
    speed_limit_rpm: float = Field(0.0, ge=0.0, le=120.0,
                                   description="joint speed cap; 0 = no cap (full speed)")
    compliance_margin: int | None = Field(None, ge=0, le=255, description="AX only, ticks")
    compliance_slope: int | None = Field(None, ge=0, le=254, description="AX only")
    p_gain: int | None = Field(None, ge=0, le=16383, description="MX only, raw")
    i_gain: int | None = Field(None, ge=0, le=16383, description="MX only, raw")
    d_gain: int | None = Field(None, ge=0, le=16383, description="MX only, raw")
    health_period_s: float = Field(
        1.0, gt=0.0, le=60.0,
        description="each joint's health read back once per period (the two alternate)")
    # A lost adapter is reopened at once-ish (a USB glitch), then at most every 2 s.
    reconnect_initial_s: float = Field(0.1, ge=0.0, le=60.0, description="first reopen delay")
    reconnect_max_s: float = Field(2.0, ge=0.0, le=600.0, description="reopen delay cap")
    reconnect_factor: float = Field(2.0, ge=1.0, le=10.0, description="delay growth per failure")

    @model_validator(mode="after")
    def _distinct_ids(self) -> ServosConfig:
        if self.pan.id == self.tilt.id:
            raise ValueError("pan.id and tilt.id must differ")
        if self.reconnect_initial_s > self.reconnect_max_s:
            raise ValueError("reconnect_initial_s must not exceed reconnect_max_s")
        return self
