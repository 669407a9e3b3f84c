"""A simulated person wearing the emulated bracelet, standing somewhere around the turret.

The scenario supplies the device side of a relloc: a :class:`MetaMotionR` emulator whose
orientation comes from a :class:`SimulatedParticipant` following the dot the turret
draws, at a pose the scenario knows (the ground truth).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from laserturret.geometry.frames import IDENTITY_QUAT, Pose4
from laserturret.geometry.pointing import PointingModel
from laserturret.geometry.trajectories import Trajectory
from laserturret.relloc.participant import ParticipantParams, SimulatedParticipant, random_pose
from laserturret.sim.metawear_board import MetaMotionR, ScriptedMotion

#: The person stands still, arm down, until the dot starts to move.
ARM_DOWN = ScriptedMotion.still(IDENTITY_QUAT)


@dataclass
class RellocScenario:
    """The emulated board and the truth about the person wearing it."""

    board: MetaMotionR
    true_pose: Pose4
    """Pose of ``base_frame`` in the person's ``human_footprint``."""
    model: PointingModel
    params: ParticipantParams
    seed: int

    @staticmethod
    def make(model: PointingModel, params: ParticipantParams, seed: int,
             center_xy: tuple[float, float]) -> RellocScenario:
        """A person at a random pose 2-4 m from the shape's centre, any heading."""
        pose = random_pose(np.random.default_rng(seed), center_xy)
        return RellocScenario(MetaMotionR(ARM_DOWN, realtime=True, seed=seed), pose, model,
                              params, seed)

    def start_following(self, trajectory: Trajectory) -> None:
        """From now on (board time) the person follows ``trajectory`` as it is drawn."""
        t0 = self.board.t_s
        times = t0 + np.arange(len(trajectory)) / trajectory.rate_hz
        self.board.source = SimulatedParticipant(
            self.model, self.true_pose, times, trajectory.points_base, self.params,
            seed=self.seed,
        )

    def user_in_base(self) -> tuple[float, float]:
        """Where the person's feet are in ``base_frame`` (x, y metres)."""
        inv = self.true_pose.inverse()
        return inv.tx, inv.ty


def user_position_error_m(true_pose: Pose4, estimate: Pose4) -> float:
    """Horizontal distance between the true and the estimated user position in
    ``base_frame``: where the turret would mark the user (thesis 4.2)."""
    a, b = true_pose.inverse(), estimate.inverse()
    return math.hypot(a.tx - b.tx, a.ty - b.ty)
