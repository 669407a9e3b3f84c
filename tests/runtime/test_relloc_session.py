"""A relloc session: refuses a shape the turret cannot draw before touching a device,
and refuses rays with no floor point.

The full session on the simulated devices runs in ``tests/cli/test_relloc_demo.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from laserturret.config import Settings
from laserturret.devices.metawear.client import MetaWearImu
from laserturret.geometry.trajectories import Trajectory, circle
from laserturret.geometry.turret import TurretUnreachableError, UnreachableReason
from laserturret.relloc.solver import RellocReason
from laserturret.runtime.compose import (
    build_imu,
    build_pointing,
    build_servo_bus,
    build_solver_settings,
    build_turret,
)
from laserturret.runtime.relloc_session import run_relloc_session
from laserturret.sim.metawear_board import MetaMotionR, ScriptedMotion


async def test_unreachable_shape_is_refused_up_front() -> None:
    s = Settings()
    too_far = Trajectory(np.array([[1.0, 0.0, 0.0], [9.0, 0.0, 0.0]]), 50.0)
    servos = build_servo_bus(s.servos)  # never started: nothing may be sent
    with pytest.raises(TurretUnreachableError) as err:
        await run_relloc_session(
            servos=servos, imu=build_imu(s.imu), turret=build_turret(s.turret),
            pointing=build_pointing(s.body, s.pointing), trajectory=too_far,
            settings=build_solver_settings(s.relloc),
        )
    assert err.value.reason is UnreachableReason.BEYOND_RANGE
    assert servos.status().commands == 0


async def test_rays_with_no_floor_point_are_refused_and_counted() -> None:
    s = Settings()
    model = build_pointing(s.body, s.pointing)
    # The user holds the arm up at a point above eye height: no floor point at all.
    board = MetaMotionR(ScriptedMotion.still(model.quat_pointing_at([3.0, 0.0, 3.0])),
                        realtime=True)
    servos = build_servo_bus(s.servos)
    imu = MetaWearImu(s.imu, board.transport_factory)
    await servos.start()
    try:
        await imu.start()
        try:
            session = await run_relloc_session(
                servos=servos, imu=imu, turret=build_turret(s.turret), pointing=model,
                trajectory=circle((1.5, 0.0), 0.5, duration_s=0.2),
                settings=build_solver_settings(s.relloc),
            )
        finally:
            await imu.close()
    finally:
        await servos.close()
    assert session.rays > 0
    assert session.rays_invalid == session.rays
    assert session.result.n_pairs == 0
    assert session.result.reason is RellocReason.TOO_FEW_PAIRS
