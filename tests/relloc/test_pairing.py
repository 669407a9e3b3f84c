"""The pairing buffer: bounded, interpolating, counting gaps and invalid rays."""

from __future__ import annotations

import math

import numpy as np
import pytest

from laserturret.config.relloc import RellocConfig
from laserturret.relloc.pairing import PairingBuffer
from laserturret.runtime.compose import build_pairing_buffer

MS = 1_000_000  # nanoseconds
T0 = 5_000 * MS  # monotonic clocks do not start at zero
ORIGIN = (0.0, 0.0, 1.7)
DOWN = (1.0, 0.0, -1.0)


def test_ray_paired_with_dot_interpolated_at_its_time() -> None:
    buf = PairingBuffer(capacity=16, max_gap_s=0.1)
    for k in range(3):
        assert buf.push_dot(T0 + 20 * k * MS, (float(k), 2.0 * k, 0.0))
    buf.push_ray(T0 + 10 * MS, ORIGIN, DOWN)
    buf.push_ray(T0 + 40 * MS, ORIGIN, DOWN)  # exactly on the last dot
    pairs = buf.pairs()
    assert len(pairs) == 2 and pairs.n_unpaired == 0
    assert np.allclose(pairs.dots, [[0.5, 1.0, 0.0], [2.0, 4.0, 0.0]])
    assert pairs.t_s == pytest.approx([(T0 + 10 * MS) / 1e9, (T0 + 40 * MS) / 1e9])
    assert np.allclose(pairs.origins, [ORIGIN, ORIGIN]) and np.allclose(pairs.directions[0], DOWN)


def test_lag_shifts_the_dot_back_in_time() -> None:
    buf = PairingBuffer(capacity=16, max_gap_s=0.1)
    for k in range(4):
        buf.push_dot(T0 + 20 * k * MS, (float(k), 0.0, 0.0))
    buf.push_ray(T0 + 50 * MS, ORIGIN, DOWN)
    assert buf.pairs(lag_s=0.0).dots[0, 0] == pytest.approx(2.5)
    assert buf.pairs(lag_s=0.02).dots[0, 0] == pytest.approx(1.5)
    assert buf.pairs(lag_s=-0.01).dots[0, 0] == pytest.approx(3.0)
    late = buf.pairs(lag_s=-0.02)  # would need a dot after the last one
    assert len(late) == 0 and late.n_unpaired == 1


def test_gaps_and_rays_outside_the_dots_are_skipped_and_counted() -> None:
    buf = PairingBuffer(capacity=16, max_gap_s=0.1)
    buf.push_dot(T0, (0.0, 0.0, 0.0))
    buf.push_dot(T0 + 500 * MS, (1.0, 0.0, 0.0))  # dots stopped for half a second
    buf.push_dot(T0 + 520 * MS, (2.0, 0.0, 0.0))
    buf.push_ray(T0 - 10 * MS, ORIGIN, DOWN)  # before the first dot
    buf.push_ray(T0 + 250 * MS, ORIGIN, DOWN)  # inside the gap
    buf.push_ray(T0 + 510 * MS, ORIGIN, DOWN)  # fine
    buf.push_ray(T0 + 600 * MS, ORIGIN, DOWN)  # after the last dot
    pairs = buf.pairs()
    assert len(pairs) == 1 and pairs.n_unpaired == 3
    assert pairs.dots[0, 0] == pytest.approx(1.5)


@pytest.mark.parametrize(
    ("origin", "direction"),
    [
        (None, None),
        (ORIGIN, None),
        (ORIGIN, (math.nan, 0.0, -1.0)),
        ((0.0, math.inf, 1.7), DOWN),
        (ORIGIN, (0.0, 0.0, 0.0)),
    ],
)
def test_invalid_rays_are_refused_and_counted(
    origin: tuple[float, float, float] | None, direction: tuple[float, float, float] | None
) -> None:
    buf = PairingBuffer(capacity=8)
    buf.push_dot(T0, (0.0, 0.0, 0.0))
    buf.push_dot(T0 + 20 * MS, (0.0, 0.0, 0.0))
    assert not buf.push_ray(T0 + 10 * MS, origin, direction)
    assert buf.n_rays == 0 and buf.n_invalid_rays == 1
    assert buf.push_ray(T0 + 11 * MS, ORIGIN, DOWN)
    pairs = buf.pairs()
    assert len(pairs) == 1 and pairs.n_invalid == 1


def test_stamps_going_backwards_and_bad_dots_are_refused() -> None:
    buf = PairingBuffer(capacity=8)
    assert buf.push_dot(T0 + 20 * MS, (0.0, 0.0, 0.0))
    assert not buf.push_dot(T0 + 10 * MS, (0.0, 0.0, 0.0))
    assert not buf.push_dot(T0 + 30 * MS, (math.nan, 0.0, 0.0))
    assert buf.n_dots == 1 and buf.n_invalid_dots == 2
    assert buf.push_ray(T0 + 20 * MS, ORIGIN, DOWN)
    assert not buf.push_ray(T0 + 19 * MS, ORIGIN, DOWN)
    assert buf.n_invalid_rays == 1


def test_memory_is_bounded_however_long_it_runs() -> None:
    buf = PairingBuffer(capacity=32, max_gap_s=0.1)
    dot_store, ray_store = buf._dots._values, buf._rays._values
    for k in range(1000):
        buf.push_dot(T0 + 20 * k * MS, (float(k), 0.0, 0.0))
        buf.push_ray(T0 + 20 * k * MS + 5 * MS, ORIGIN, DOWN)
    assert buf.n_dots == buf.n_rays == buf.capacity == 32
    assert buf.n_overwritten == 2 * (1000 - 32)
    assert buf._dots._values is dot_store and buf._rays._values is ray_store  # no regrowth
    pairs = buf.pairs()
    # The oldest kept ray has no dot before it (that dot was overwritten first).
    assert len(pairs) == 31 and pairs.n_unpaired == 1
    assert np.all(np.diff(pairs.t_s) > 0)
    assert pairs.dots[:, 0] == pytest.approx(np.arange(1000 - 31, 1000) - 0.75)


def test_since_filters_and_clear_resets() -> None:
    buf = build_pairing_buffer(RellocConfig())
    assert buf.capacity == RellocConfig().buffer_capacity
    for k in range(10):
        buf.push_dot(T0 + 20 * k * MS, (float(k), 0.0, 0.0))
        buf.push_ray(T0 + 20 * k * MS, ORIGIN, DOWN)
    buf.push_ray(T0 + 500 * MS, None, None)
    assert len(buf.pairs(since_ns=T0 + 100 * MS)) == 5
    buf.clear()
    assert buf.n_dots == buf.n_rays == buf.n_invalid_rays == buf.n_overwritten == 0
    assert len(buf.pairs()) == 0


def test_constructor_rejects_nonsense() -> None:
    with pytest.raises(ValueError, match="capacity"):
        PairingBuffer(capacity=1)
    with pytest.raises(ValueError, match="max_gap_s"):
        PairingBuffer(max_gap_s=0.0)
