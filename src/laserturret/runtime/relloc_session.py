"""One relloc session on the device roles: draw the shape, pair, solve (thesis 3.4).

The turret draws the trajectory at its rate, one SyncWrite per tick; every commanded
dot is stamped when it goes to the bus. Every IMU sample becomes a pointing ray
stamped at its arrival; a ray with no floor point is refused and counted. Rays are
paired with the dot commanded at (ray time - lag) and the solve runs in an executor,
so the loop keeps ticking. ``laserturret relloc demo`` runs it on the simulated
devices; the daemon's relloc states are meant to call :func:`run_relloc_session`.
"""

from __future__ import annotations

import asyncio
import contextlib
from dataclasses import dataclass

import numpy as np

from laserturret.devices.imu import Imu
from laserturret.devices.servo_bus import ServoBus
from laserturret.geometry.pointing import Miss, PointingModel
from laserturret.geometry.trajectories import Trajectory
from laserturret.geometry.turret import Turret
from laserturret.relloc.pairing import NS_PER_S, PairingBuffer
from laserturret.relloc.solver import RellocResult, SolverSettings, submit_solve
from laserturret.runtime.tick import Ticker, TickStats, monotonic_ns

#: The last dot is held this long after the shape ends: a user who trails the dot is
#: still pointing at its last part, and those rays pair with the held dot.
TAIL_S = 0.5


@dataclass(frozen=True, slots=True)
class RellocSession:
    """What a session did and what it found."""

    result: RellocResult
    dots_commanded: int
    dots_refused: int
    rays: int
    rays_invalid: int
    ticks: TickStats


async def run_relloc_session(
    *,
    servos: ServoBus,
    imu: Imu,
    turret: Turret,
    pointing: PointingModel,
    trajectory: Trajectory,
    settings: SolverSettings,
    fix_z_m: float | None = 0.0,
) -> RellocSession:
    """Draw ``trajectory`` with the turret while pairing the user's rays, then solve.

    ``servos`` and ``imu`` must be started. ``fix_z_m`` holds the turret's height in
    the human frame (0: both frames on the floor); ``None`` estimates it.

    Raises:
        TurretUnreachableError: a trajectory point the turret cannot reach.
    """
    pan, tilt = turret.inverse_batch(trajectory.points_base).require_all()
    n = len(trajectory)
    buffer = PairingBuffer(capacity=4 * n + 64, max_gap_s=2.5 / trajectory.rate_hz)
    stamps = np.zeros(n, dtype=np.int64)
    sent = np.zeros(n, dtype=bool)
    rays = 0

    async def collect_rays() -> None:
        nonlocal rays
        async for sample in imu.samples():
            ray = pointing.ray(sample.q_world_sensor)
            if isinstance(pointing.intersect(ray), Miss):
                # No floor point (above the horizon, out of range): whatever the user
                # points at, it is not the dot on the floor.
                buffer.push_ray(sample.stamp_ns, None, None)
            else:
                buffer.push_ray(sample.stamp_ns, ray.origin, ray.direction)
            rays += 1

    ticker = Ticker(trajectory.rate_hz)
    collector = asyncio.create_task(collect_rays())
    held: int | None = None  # index of the last dot the bus accepted
    end = n + round(TAIL_S * trajectory.rate_hz)
    try:
        async for tick in ticker.run():
            i = tick.index  # a skipped tick skips its point: the shape keeps its timing
            if i >= end:
                break
            stamp = monotonic_ns()
            if i >= n:
                # Nothing new is commanded: the dot stays where the bus last put it.
                if held is not None:
                    buffer.push_dot(stamp, trajectory.points_base[held])
            elif servos.command(float(pan[i]), float(tilt[i]), stamp).accepted:
                buffer.push_dot(stamp, trajectory.points_base[i])
                stamps[i], sent[i] = stamp, True
                held = i
    finally:
        collector.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await collector

    pairs = buffer.pairs()
    dot_path = (stamps[sent] / NS_PER_S, trajectory.points_base[sent])
    result = await submit_solve(
        pairs.origins, pairs.directions, pairs.dots, pairs.t_s,
        settings=settings, fix_z_m=fix_z_m, dot_path=dot_path,
    )
    return RellocSession(
        result=result,
        dots_commanded=int(sent.sum()),
        dots_refused=n - int(sent.sum()),
        rays=rays,
        rays_invalid=pairs.n_invalid,
        ticks=ticker.stats(),
    )
