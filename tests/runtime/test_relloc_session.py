"""A relloc session: refuses a shape the turret cannot draw before touching a device.

The full session on the simulated devices runs in ``tests/cli/test_relloc_demo.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from laserturret.config import Settings
from laserturret.devices.metawear.client import create_imu
from laserturret.devices.servo_bus import create_servo_bus
from laserturret.geometry.pointing import PointingModel
from laserturret.geometry.trajectories import Trajectory
from laserturret.geometry.turret import Turret, TurretUnreachableError, UnreachableReason
from laserturret.runtime.relloc_session import run_relloc_session


async def test_unreachable_shape_is_refused_up_front() -> None:
    s = Settings()
    too_far = Trajectory(np.array([[1.0, 0.0, 0.0], [9.0, 0.0, 0.0]]), 50.0)
    servos = create_servo_bus(s.servos)  # never started: nothing may be sent
    with pytest.raises(TurretUnreachableError) as err:
        await run_relloc_session(
            servos=servos, imu=create_imu(s.imu), turret=Turret.from_config(s.turret),
            pointing=PointingModel.from_config(s.body, s.pointing), trajectory=too_far,
            config=s.relloc,
        )
    assert err.value.reason is UnreachableReason.BEYOND_RANGE
    assert servos.status().commands == 0
