"""The composition root: the one place that turns config sections into objects.

Geometry takes plain frozen values (a :class:`Turret`, a :class:`PointingModel`) and
never reads config nor falls back to a default one; the relloc solver takes the frozen
``[relloc]`` section itself (:class:`~laserturret.config.relloc.RellocConfig`), so its
settings are defined once. The functions here build the values from the validated
sections, and the device roles from the backend registries of ``devices/`` plus the
simulated backends of :mod:`laserturret.runtime.simulated` (imported only when a ``sim``
backend is chosen) and the ``replay`` backends of :mod:`laserturret.runtime.replay`, which
take their data from the :class:`DeviceContext` given to :func:`build_devices`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Protocol

import numpy as np

from laserturret.config import Settings
from laserturret.config.geometry import (
    BodyConfig,
    DwellConfig,
    PointingConfig,
    TrajectoryConfig,
    TurretConfig,
)
from laserturret.config.imu import ImuConfig
from laserturret.config.laser import LaserConfig
from laserturret.config.mobile_base import MobileBaseConfig
from laserturret.config.relloc import RellocConfig
from laserturret.config.servos import ServosConfig
from laserturret.devices import imu as imu_role
from laserturret.devices import laser as laser_role
from laserturret.devices import mobile_base as base_role
from laserturret.devices import servo_bus as servo_role
from laserturret.geometry.dwell import Decimator, DwellDetector
from laserturret.geometry.frames import Pose4, quat_normalize, quat_tuple
from laserturret.geometry.planes import Plane
from laserturret.geometry.pointing import BodyMeasures, PointingModel
from laserturret.geometry.trajectories import Trajectory, infinity
from laserturret.geometry.turret import JointAngles, JointLimits, Turret
from laserturret.relloc.pairing import PairingBuffer
from laserturret.runtime.behaviours.relloc_session import RellocPlan
from laserturret.runtime.robot import Devices, Models


def build_turret(cfg: TurretConfig) -> Turret:
    """The turret of ``[turret]`` (``coaxial`` ignores ``offset_m``)."""
    return Turret(
        height_m=cfg.height_m,
        offset_m=cfg.offset_m if cfg.model == "offset" else 0.0,
        limits=JointLimits(
            math.radians(cfg.pan_min_deg),
            math.radians(cfg.pan_max_deg),
            math.radians(cfg.tilt_min_deg),
            math.radians(cfg.tilt_max_deg),
        ),
        max_range_m=cfg.max_range_m,
        servo=cfg.servo,
        wall=Plane.make(cfg.wall.point_m, cfg.wall.normal),
    )


def build_body(cfg: BodyConfig) -> BodyMeasures:
    """The user's body of ``[body]``: measured values where given, derived elsewhere."""
    return BodyMeasures.from_height(
        cfg.height_m,
        cfg.handedness,
        eye_height_m=cfg.eye_height_m,
        shoulder_height_m=cfg.shoulder_height_m,
        shoulder_lateral_m=cfg.shoulder_lateral_m,
        shoulder_to_wrist_m=cfg.shoulder_to_wrist_m,
        wrist_to_fingertip_m=cfg.wrist_to_fingertip_m,
    )


def build_pointing(body: BodyConfig, pointing: PointingConfig) -> PointingModel:
    """The pointing model of the configured user and IMU mounting."""
    q = quat_normalize(pointing.imu_mount_quat)
    axis = np.asarray(pointing.arm_axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    return PointingModel(
        body=build_body(body),
        mount_quat=quat_tuple(q),
        arm_axis=(float(axis[0]), float(axis[1]), float(axis[2])),
        yaw_origin_rad=pointing.yaw_origin_rad,
        max_range_m=pointing.max_range_m,
    )


def build_infinity(cfg: TrajectoryConfig, z_m: float = 0.0) -> Trajectory:
    """The relloc infinity shape of ``[trajectory]`` (listing B.6), ``loops`` times."""
    loop = infinity(cfg.center_m, cfg.size_m, cfg.duration_s, cfg.rate_hz, z_m)
    return Trajectory(np.tile(loop.points_base, (cfg.loops, 1)), loop.rate_hz)


def build_dwell(cfg: DwellConfig) -> DwellDetector:
    """The 3 s dwell detector of ``[dwell]`` (listing B.7)."""
    return DwellDetector(cfg.samples, cfg.threshold_m)


def build_decimator(cfg: DwellConfig) -> Decimator:
    """The path decimator of ``[dwell]`` (thesis 3.6.3)."""
    return Decimator(cfg.decimation_m)


def build_relloc_plan(cfg: RellocConfig) -> RellocPlan:
    """How the daemon runs relloc, from ``[relloc]``."""
    return RellocPlan(
        early_stop=cfg.early_stop, max_loops=cfg.max_loops, settle_s=cfg.settle_s,
        settle_m=cfg.settle_m, settle_deg=cfg.settle_deg, trigger=cfg.trigger,
        trigger_window_s=cfg.trigger_window_s, trigger_residual_deg=cfg.trigger_residual_deg,
        trigger_hold_s=cfg.trigger_hold_s, live_lead_m=cfg.live_lead_m)


def build_pairing_buffer(cfg: RellocConfig) -> PairingBuffer:
    """A pairing buffer sized by ``[relloc] buffer_capacity`` and ``max_gap_s``."""
    return PairingBuffer(cfg.buffer_capacity, cfg.max_gap_s)


# Each role's registry: the hardware backends of devices/, the simulated composite and
# the player of a recording.
SERVO_BACKENDS = {**servo_role.BACKENDS,
                  "sim": "laserturret.runtime.simulated:SimulatedServoBus",
                  "replay": "laserturret.runtime.replay.backends:ReplayServoBus"}
MOBILE_BASE_BACKENDS = {**base_role.BACKENDS,
                        "sim": "laserturret.runtime.simulated:SimulatedKobukiBase",
                        "replay": "laserturret.runtime.replay.backends:ReplayMobileBase"}
IMU_BACKENDS = {**imu_role.BACKENDS, "sim": "laserturret.runtime.simulated:SimulatedImu",
                "sim-bluez": "laserturret.runtime.simulated_bluez:SimulatedBluezImu",
                "replay": "laserturret.runtime.replay.backends:ReplayImu"}
LASER_BACKENDS = {**laser_role.BACKENDS, "sim": "laserturret.runtime.simulated:SimulatedLaser",
                  "replay": "laserturret.runtime.replay.backends:ReplayLaser"}


class DeviceContext(Protocol):
    """What some backends need beyond their config section (the recording a ``replay``
    backend plays): handed to each device once it is built."""

    def attach(self, device: object) -> None:
        """Give ``device`` what it needs, if it is one of this context's backends."""


def build_servo_bus(cfg: ServosConfig) -> servo_role.ServoBus:
    """The servo bus of ``[servos]`` (not started)."""
    return servo_role.create_servo_bus(cfg, SERVO_BACKENDS)


def build_mobile_base(
    cfg: MobileBaseConfig, clock: Callable[[], int] = time.monotonic_ns
) -> base_role.MobileBase:
    """The mobile base of ``[mobile_base]`` (not started)."""
    return base_role.create_mobile_base(cfg, clock, MOBILE_BASE_BACKENDS)


def build_imu(cfg: ImuConfig, clock_ns: Callable[[], int] = time.monotonic_ns) -> imu_role.Imu:
    """The wrist IMU of ``[imu]`` (not started)."""
    return imu_role.create_imu(cfg, clock_ns=clock_ns, backends=IMU_BACKENDS)


def build_laser(cfg: LaserConfig, base: base_role.MobileBase | None) -> laser_role.Laser:
    """The laser switch of ``[laser]`` (not started); ``base`` for the ``kobuki`` backend."""
    return laser_role.create_laser(cfg, base=base, backends=LASER_BACKENDS)


def build_mount(cfg: TurretConfig) -> Pose4:
    """``base_frame`` in the mobile base's frame, from ``[turret.mount]``."""
    m = cfg.mount
    return Pose4(m.x_m, m.y_m, 0.0, math.radians(m.yaw_deg))


def build_daemon_turret(turret: TurretConfig, servos: ServosConfig) -> Turret:
    """The turret whose joint limits are the tighter of ``[turret]`` and the servos' soft
    limits, so the envelope never admits a target the bus would clamp (and so miss)."""
    t = build_turret(turret)
    lim = t.limits
    limits = JointLimits(
        max(lim.pan_min_rad, math.radians(servos.pan.min_deg)),
        min(lim.pan_max_rad, math.radians(servos.pan.max_deg)),
        max(lim.tilt_min_rad, math.radians(servos.tilt.min_deg)),
        min(lim.tilt_max_rad, math.radians(servos.tilt.max_deg)),
    )
    return Turret(height_m=t.height_m, offset_m=t.offset_m, limits=limits,
                  max_range_m=t.max_range_m, servo=turret.servo, wall=t.wall)


def build_models(settings: Settings) -> Models:
    """Everything the robot computes with, from the whole configuration."""
    turret = build_daemon_turret(settings.turret, settings.servos)
    return Models(
        turret=turret,
        pointing=build_pointing(settings.body, settings.pointing),
        mount=build_mount(settings.turret),
        relloc_shape=build_infinity(settings.trajectory),
        solver=settings.relloc,
        relloc_plan=build_relloc_plan(settings.relloc),
        dwell_samples=settings.dwell.samples,
        dwell_threshold_m=settings.dwell.threshold_m,
        decimation_m=settings.dwell.decimation_m,
        base_config=settings.mobile_base,
        runtime=settings.runtime,
        rate_hz=settings.loop.rate_hz,
        tick_spin_s=settings.loop.spin_ms / 1e3,
        wall=turret.wall if turret.wall is not None else Plane.make(
            settings.turret.wall.point_m, settings.turret.wall.normal),
        park=JointAngles(math.radians(settings.servos.pan.park_deg),
                         math.radians(settings.servos.tilt.park_deg)),
    )


def build_devices(settings: Settings, clock_ns: Callable[[], int] = time.monotonic_ns,
                  *, context: DeviceContext | None = None) -> Devices:
    """The four device roles of ``settings`` (not started), each given ``context``."""
    base = build_mobile_base(settings.mobile_base, clock_ns)
    devices = Devices(
        servos=build_servo_bus(settings.servos),
        base=base,
        imu=build_imu(settings.imu, clock_ns),
        laser=build_laser(settings.laser, base),
    )
    if context is not None:
        for device in (devices.servos, devices.base, devices.imu, devices.laser):
            context.attach(device)
    return devices
