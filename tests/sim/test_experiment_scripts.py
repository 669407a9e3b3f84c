"""The simulated participants' population: seeded, varied, and inside the bounds that
keep their steering stable."""

from __future__ import annotations

import math

import numpy as np

from laserturret.sim import experiment_scripts as es


def test_participants_are_seeded() -> None:
    assert es.draw_participant(3, seed=5) == es.draw_participant(3, seed=5)
    assert es.draw_participant(3, seed=5) != es.draw_participant(3, seed=6)


def test_participants_vary_in_body_and_behaviour() -> None:
    people = [es.draw_participant(k, seed=1) for k in range(1, 41)]
    for values in ([p.height_m for p in people], [p.traits.bias_rad[0] for p in people],
                   [p.traits.lag_s for p in people], [p.traits.noise_rad for p in people],
                   [p.traits.gain_per_s for p in people]):
        assert len(set(values)) == len(people) and np.std(values) > 0.0
    sd = math.radians(es.AIM_BIAS_SD_DEG)
    for p in people:
        assert es.HEIGHT_RANGE_M[0] <= p.height_m <= es.HEIGHT_RANGE_M[1]
        assert math.hypot(*p.traits.bias_rad) <= es.AIM_BIAS_MAX_SD * sd
        loop = p.traits.gain_per_s * (p.traits.reaction_s + es.SYSTEM_DELAY_S)
        assert es.LOOP_GAIN_RANGE[0] <= loop <= es.LOOP_GAIN_RANGE[1]
    # Both signs of error, both axes: no participant-wide direction was built in.
    left = [p.traits.bias_rad[0] for p in people]
    up = [p.traits.bias_rad[1] for p in people]
    assert min(left) < 0.0 < max(left) and min(up) < 0.0 < max(up)
