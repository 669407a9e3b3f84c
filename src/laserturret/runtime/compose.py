"""The composition root: the one place that turns config sections into objects.

Geometry and relloc take plain frozen values (a :class:`Turret`, a :class:`PointingModel`,
:class:`SolverSettings`); they never read config nor fall back to a default one. The
functions here build them from the validated sections; :mod:`laserturret.runtime.system`
builds the devices.
"""

from __future__ import annotations

import math

import numpy as np

from laserturret.config.geometry import (
    BodyConfig,
    DwellConfig,
    PointingConfig,
    TrajectoryConfig,
    TurretConfig,
)
from laserturret.config.relloc import RellocConfig
from laserturret.geometry.dwell import Decimator, DwellDetector
from laserturret.geometry.frames import quat_normalize, quat_tuple
from laserturret.geometry.planes import Plane
from laserturret.geometry.pointing import BodyMeasures, PointingModel
from laserturret.geometry.trajectories import Trajectory, infinity
from laserturret.geometry.turret import JointLimits, Turret
from laserturret.relloc.pairing import PairingBuffer
from laserturret.relloc.solver import SolverSettings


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
    """The relloc infinity shape of ``[trajectory]`` (listing B.6)."""
    return infinity(cfg.center_m, cfg.size_m, cfg.duration_s, cfg.rate_hz, z_m)


def build_dwell(cfg: DwellConfig) -> DwellDetector:
    """The 3 s dwell detector of ``[dwell]`` (listing B.7)."""
    return DwellDetector(cfg.samples, cfg.threshold_m)


def build_decimator(cfg: DwellConfig) -> Decimator:
    """The path decimator of ``[dwell]`` (thesis 3.6.3)."""
    return Decimator(cfg.decimation_m)


def build_solver_settings(cfg: RellocConfig) -> SolverSettings:
    """The relloc solver's settings from ``[relloc]``."""
    return SolverSettings(
        threshold_deg=cfg.threshold_deg,
        min_pairs=cfg.min_pairs,
        min_span_deg=cfg.min_span_deg,
        loss=cfg.loss,
        loss_scale_deg=cfg.loss_scale_deg,
        outlier_deg=cfg.outlier_deg,
        yaw_grid=cfg.yaw_grid,
        starts=cfg.starts,
        max_iterations=cfg.max_iterations,
        lag_min_s=cfg.lag_min_s,
        lag_max_s=cfg.lag_max_s,
        lag_alpha=cfg.lag_alpha,
        lag_effective_fraction=cfg.lag_effective_fraction,
        pitch_offset_max_deg=cfg.pitch_offset_max_deg,
        max_abs_tz_m=cfg.max_abs_tz_m,
        max_range_m=cfg.max_range_m,
        max_sigma_m=cfg.max_sigma_m,
    )


def build_pairing_buffer(cfg: RellocConfig) -> PairingBuffer:
    """A pairing buffer sized by ``[relloc] buffer_capacity`` and ``max_gap_s``."""
    return PairingBuffer(cfg.buffer_capacity, cfg.max_gap_s)
