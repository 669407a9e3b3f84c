"""Configuration of the daemon: safety thresholds, relloc use, feedback, the service."""

from __future__ import annotations

import ipaddress

from pydantic import Field, model_validator

from laserturret.config._model import Section


class RuntimeConfig(Section):
    """The daemon's safety envelope and timing (see ``docs/safety.md``)."""

    stale_pointing_s: float = Field(
        0.5, gt=0.0, le=5.0, description="no valid ray this long while steering: base stops"
    )
    loop_stall_s: float = Field(
        0.2, gt=0.0, le=5.0, description="a tick this late: base stops, laser off, demo pauses"
    )
    relloc_attempts: int = Field(3, ge=1, le=20, description="tries before a demo aborts")
    relloc_expiry_s: float = Field(
        0.0, ge=0.0, description="an estimate expires after this long (0: held until replaced)"
    )
    goal_timeout_s: float = Field(120.0, gt=0.0, description="give up driving after this")
    range_turn_margin_deg: float = Field(
        10.0, ge=0.0, le=60.0,
        description="a target outside the pan range: turn until it is this far inside",
    )
    reconnect_timeout_s: float = Field(
        30.0, gt=0.0, description="a device lost longer than this aborts the demo"
    )
    shutdown_timeout_s: float = Field(
        2.0, gt=0.0, le=30.0, description="SIGINT/SIGTERM: everything safe within this"
    )
    status_interval_s: float = Field(0.2, gt=0.0, description="terminal status line period")


class ParticipantConfig(Section):
    """The simulated person of the default (simulated) configuration.

    Angles in degrees, times in seconds. ``aim_bias_deg`` is the RMS of the person's
    systematic pointing error (the thesis' feedback experiment: about 0.5 m at 2 m
    without feedback); ``correction_gain`` how fast they steer the visible dot onto
    what they mean (1/s).
    """

    stand_min_m: float = Field(2.0, gt=0.5, description="from the relloc shape's centre")
    stand_max_m: float = Field(3.5, gt=0.5)
    height_min_m: float = Field(1.60, gt=1.0, lt=2.5)
    height_max_m: float = Field(1.95, gt=1.0, lt=2.5)
    lag_s: float = Field(0.1, ge=-1.0, le=2.0, description="trails the dot by this")
    noise_deg: float = Field(0.5, ge=0.0, le=20.0, description="RMS of the arm's sway")
    aim_bias_deg: float = Field(6.0, ge=0.0, le=30.0)
    reaction_s: float = Field(0.35, ge=0.0, le=3.0, description="visual reaction delay")
    correction_gain: float = Field(2.5, ge=0.0, le=20.0)
    goal_min_m: float = Field(1.2, gt=0.0, description="the goal, from the robot's start")
    goal_max_m: float = Field(2.5, gt=0.0)


class SimWallConfig(Section):
    """A wall in the simulated world, which the daemon is not told (``calibrate wall``
    finds it). Vertical, in the turret's ``base_frame`` at the robot's start pose: the
    foot of the perpendicular from the pan axis is ``distance_m`` away at
    ``bearing_deg`` (counter-clockwise from the turret's zero pan), the wall faces the
    turret. Only ``runtime/world.py`` reads it, to give the beam a surface to meet."""

    distance_m: float = Field(3.0, gt=0.5, le=20.0)
    bearing_deg: float = Field(0.0, ge=-180.0, le=180.0)


class SimConfig(Section):
    """The simulated world of the default configuration."""

    participant: ParticipantConfig = ParticipantConfig()
    wall: SimWallConfig | None = None
    follow_drive: bool = Field(
        True, description="with [relloc] live_lead_m, the person follows the leading dot "
        "while the base drives (false: rests the arm, as one who was not told to)")


class RecordConfig(Section):
    """Recording and the live view (``docs/recording.md``)."""

    dir: str = Field("", description="record every run into this directory ('': only --record)")
    live_host: str = Field("127.0.0.1", min_length=1, description="the live view's address")
    live_port: int = Field(8765, ge=0, le=65535, description="the live view's port (0: any)")
    live_allow_remote: bool = Field(
        False, description="serve the live view on a live_host beyond this machine "
        "(it has no authentication: reach it with ssh -L instead)")

    @model_validator(mode="after")
    def _live_on_loopback(self) -> RecordConfig:
        # The stream shows where people stand and has no authentication: another
        # address must be asked for by name, not reached by a typo.
        if not self.live_allow_remote and not is_loopback_host(self.live_host):
            raise ValueError(
                f"live_host {self.live_host!r} is reachable from other machines and the "
                "live view has no authentication: set live_allow_remote = true to serve "
                "it there, or keep 127.0.0.1 and use ssh -L (docs/security.md)")
        return self


def is_loopback_host(host: str) -> bool:
    """Whether ``host`` is this machine only: ``localhost`` or an address in 127.0.0.0/8
    or ``::1`` (``0.0.0.0``, ``::``, a LAN address or any other name are not)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False
