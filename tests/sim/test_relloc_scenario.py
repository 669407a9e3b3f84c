"""The relloc scenario: the truth it keeps and the error measure."""

from __future__ import annotations

import math

import pytest

from laserturret.config import Settings
from laserturret.geometry.frames import Pose4
from laserturret.geometry.pointing import Miss
from laserturret.geometry.trajectories import infinity
from laserturret.relloc.participant import ParticipantParams
from laserturret.runtime.compose import build_pointing
from laserturret.sim.relloc_scenario import RellocScenario, user_position_error_m


def test_user_in_base_is_the_inverse_pose() -> None:
    s = Settings()
    model = build_pointing(s.body, s.pointing)
    sc = RellocScenario.make(model, ParticipantParams(), seed=4, center_xy=(1.5, 0.0))
    x, y = sc.user_in_base()
    back = sc.true_pose.apply([x, y, 0.0])
    assert math.hypot(back[0], back[1]) == pytest.approx(0.0, abs=1e-12)
    assert 2.0 <= math.hypot(x - 1.5, y) <= 4.0


def test_following_starts_at_board_time() -> None:
    s = Settings()
    model = build_pointing(s.body, s.pointing)
    quiet = ParticipantParams(lag_s=0.0, noise_deg=0.0, bias_deg=0.0, origin_sd_m=0.0)
    sc = RellocScenario.make(model, quiet, seed=1, center_xy=(1.5, 0.0))
    sc.board.t_s = 12.0
    path = infinity()
    sc.start_following(path)
    q = sc.board.source.orientation_at(12.0 + 1.0)
    hit = model.floor_point(q)
    target = sc.true_pose.apply(path.points_base[50])
    assert not isinstance(hit, Miss)
    assert hit == pytest.approx(target, abs=1e-6)


def test_user_error_is_zero_for_the_truth_and_grows_with_yaw() -> None:
    truth = Pose4(1.0, -2.0, 0.0, 0.7)
    assert user_position_error_m(truth, truth) == 0.0
    rotated = Pose4(1.0, -2.0, 0.0, 0.7 + math.radians(5))
    assert user_position_error_m(truth, rotated) == pytest.approx(
        math.hypot(1.0, 2.0) * 2 * math.sin(math.radians(2.5)), rel=1e-9)
