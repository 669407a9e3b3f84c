"""The relloc experiment: the nine places, their shuffled order, and one simulated
participant end to end (the turret marks the place, relloc, the estimate is recorded)."""

from __future__ import annotations

import asyncio
import math
from pathlib import Path

import numpy as np
import pytest

from laserturret.config import Settings
from laserturret.experiments import relloc
from laserturret.experiments.runner import ExperimentOptions, run_experiment
from laserturret.geometry.turret import Unreachable
from laserturret.record import channels as ch
from laserturret.record import open_recording
from laserturret.report.trials import load_inputs
from laserturret.runtime.compose import build_daemon_turret
from laserturret.sim.experiment_scripts import draw_participant

from .conftest import FAST_SETTINGS


def test_the_nine_places_are_distinct_and_the_turret_can_mark_each() -> None:
    s = Settings()
    places = relloc.places_base((s.trajectory.center_m[0], s.trajectory.center_m[1]))
    assert len(places) == 9 and len(set(places)) == 9
    turret = build_daemon_turret(s.turret, s.servos)
    for x, y in places:
        assert not isinstance(turret.solve(np.array([x, y, 0.0])), Unreachable), (x, y)
        assert 2.0 - 1e-9 <= math.dist((x, y), s.trajectory.center_m) <= 3.5 + 1e-9


def test_each_participant_gets_a_shuffled_order() -> None:
    orders = [relloc.place_order(p, seed=1, positions=9) for p in range(1, 6)]
    assert all(sorted(o) == list(range(9)) for o in orders)
    assert len({tuple(o) for o in orders}) == 5
    assert relloc.place_order(2, seed=1, positions=9) == orders[1]  # seeded
    assert relloc.place_order(2, seed=1, positions=3) == orders[1][:3]


@pytest.mark.parametrize("kwargs", [{"positions": 0}, {"positions": 10},
                                    {"countdown_s": math.inf}])
def test_bad_options_are_refused(kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        relloc.RellocOptions(**kwargs)  # type: ignore[arg-type]


#: Participant 1 of this seed is built like the configured body (1.86 m against 1.835 m)
#: and aims true up and down (0.9 deg; 3.4 deg to the left, which relloc takes as yaw).
TRUE_AIMER_SEED = 42


async def test_a_simulated_participant_is_localized_from_a_known_place(tmp_path: Path) -> None:
    participant = draw_participant(1, TRUE_AIMER_SEED)
    assert abs(participant.height_m - 1.835) < 0.05
    assert abs(math.degrees(participant.traits.bias_rad[1])) < 1.0
    options = relloc.RellocOptions(positions=1, countdown_s=0.2)
    report = await run_experiment(FAST_SETTINGS, relloc.NAME, options,
                                  ExperimentOptions(1, seed=TRUE_AIMER_SEED, out_dir=tmp_path),
                                  asyncio.Event())
    d = report.as_dict()
    assert report.completed and d["sessions"][0]["safe_shutdown"], d
    path = tmp_path / "relloc-p01.mcap"
    (trial,) = load_inputs([path]).relloc
    centre = FAST_SETTINGS.trajectory.center_m
    index = relloc.place_order(1, seed=TRUE_AIMER_SEED, positions=1)[0]
    assert np.allclose(trial.true_m, relloc.places_base((centre[0], centre[1]))[index])
    assert trial.accepted and trial.reason == "accepted"
    assert trial.estimate_m is not None
    # The participant stood on the mark (within a few cm) and aims true: relloc finds
    # them about as well as in the relloc demo.
    assert math.dist(trial.estimate_m, trial.true_m) < 0.5
    assert trial.yaw_error_deg is not None and abs(trial.yaw_error_deg) < 10.0
    assert d["relloc_mean_error_m"] == pytest.approx(math.dist(trial.estimate_m, trial.true_m),
                                                     abs=1e-3)
    with open_recording(path) as rec:
        states = [m.message["state"] for m in rec.messages(ch.STATE)]
        results = list(rec.messages(ch.RELLOC_RESULT))
    assert states == ["marking_place", "countdown", "relloc", "marking_estimate", "done"]
    assert len(results) == 1
