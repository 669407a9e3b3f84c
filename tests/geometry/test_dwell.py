"""Dwell detection fires after exactly N steady samples; decimation keeps its spacing."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from laserturret.config import DwellConfig
from laserturret.geometry.dwell import Decimator, DwellDetector, decimate
from laserturret.runtime.compose import build_decimator, build_dwell


def _push_all(d: DwellDetector, pts: np.ndarray) -> list[bool]:
    return [d.push(float(x), float(y)) for x, y in pts]


def test_defaults_from_config() -> None:
    d = build_dwell(DwellConfig())
    assert d.samples == 150 and d.threshold_m == 0.15
    assert build_decimator(DwellConfig()).min_spacing_m == 0.20


@settings(max_examples=40)
@given(
    st.integers(2, 200),
    st.floats(0.01, 1.0),
    st.floats(-5, 5),
    st.floats(-5, 5),
    st.integers(0, 2**32 - 1),
)
def test_fires_after_exactly_n_steady_samples(
    n: int, thr: float, x0: float, y0: float, seed: int
) -> None:
    """Jitter within the threshold: silent for N - 1 samples, fires on the N-th."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(0.0, thr * 0.999, n)
    a = rng.uniform(0.0, 2 * math.pi, n)
    pts = np.column_stack([x0 + r * np.cos(a), y0 + r * np.sin(a)])
    pts[0] = (x0, y0)
    d = DwellDetector(n, thr)
    fired = _push_all(d, pts)
    assert fired == [False] * (n - 1) + [True]
    assert len(d) == n


def test_keeps_firing_until_cleared() -> None:
    d = DwellDetector(5, 0.1)
    assert _push_all(d, np.zeros((7, 2))) == [False] * 4 + [True] * 3
    d.clear()
    assert len(d) == 0 and d.oldest is None
    assert _push_all(d, np.ones((5, 2))) == [False] * 4 + [True]


def test_one_sample_out_of_threshold_blocks_until_it_leaves_the_window() -> None:
    n = 10
    d = DwellDetector(n, 0.1)
    pts = np.zeros((30, 2))
    pts[12] = (0.5, 0.0)  # an outlier
    fired = _push_all(d, pts)
    # Windows containing sample 12 (ending at 12..21) do not fire; sample 12 is the
    # oldest of the window ending at 21, which fails too (all others are 0.5 away).
    assert fired[9] and fired[11]
    assert not any(fired[12:22])
    assert all(fired[22:])


def test_distance_is_measured_from_the_oldest() -> None:
    """A slow drift: each step small, but the window spans more than the threshold."""
    d = DwellDetector(5, 0.1)
    drift = np.column_stack([np.arange(5) * 0.03, np.zeros(5)])  # 0.12 m over the window
    assert not any(_push_all(d, drift))
    d.clear()
    assert _push_all(d, drift * 0.8)[-1]  # 0.096 m: within


def test_threshold_is_inclusive() -> None:
    d = DwellDetector(2, 0.5)
    assert not d.push(0.0, 0.0)
    assert d.push(0.3, 0.4)


def test_oldest_is_the_window_anchor() -> None:
    d = DwellDetector(3, 1.0)
    for k in range(5):
        d.push(float(k), 0.0)
    assert d.oldest == (2.0, 0.0)


def test_non_finite_sample_breaks_the_dwell() -> None:
    d = DwellDetector(3, 0.1)
    d.push(0.0, 0.0)
    d.push(0.0, 0.0)
    assert not d.push(math.nan, 0.0)
    assert len(d) == 0
    assert _push_all(d, np.zeros((3, 2))) == [False, False, True]


def test_no_allocation_per_sample() -> None:
    d = DwellDetector(150, 0.15)
    buffers = (d._buf, d._diff, d._d2, d._ref)
    _push_all(d, np.zeros((400, 2)))
    assert all(a is b for a, b in zip(buffers, (d._buf, d._diff, d._d2, d._ref), strict=True))


@pytest.mark.parametrize("kwargs", [{"samples": 1}, {"threshold_m": 0.0}])
def test_bad_parameters(kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        DwellDetector(**kwargs)  # type: ignore[arg-type]


# --- decimation ----------------------------------------------------------------------


path = st.lists(
    st.tuples(st.floats(-3, 3), st.floats(-3, 3)), min_size=1, max_size=80
).map(lambda v: np.array(v, dtype=np.float64))


@settings(max_examples=80)
@given(path, st.floats(0.0, 1.0))
def test_decimation_keeps_the_spacing(p: np.ndarray, spacing: float) -> None:
    kept = decimate(p, spacing)
    np.testing.assert_array_equal(kept[0], p[0])  # the first point is always kept
    if len(kept) > 1:
        gaps = np.diff(kept, axis=0)
        assert np.hypot(gaps[:, 0], gaps[:, 1]).min() >= spacing
    # Every dropped point was closer than the spacing to the last point kept before it.
    last = p[0]
    j = 1
    for q in p[1:]:
        gap = math.hypot(*(q - last))
        if j < len(kept) and np.array_equal(q, kept[j]) and gap >= spacing:
            last, j = q, j + 1
        else:
            assert gap < spacing
    assert j == len(kept)


def test_zero_spacing_keeps_every_point() -> None:
    p = np.array([[0.0, 0.0], [0.0, 0.0], [0.1, 0.0]])
    np.testing.assert_array_equal(decimate(p, 0.0), p)


def test_decimation_default_is_20_cm() -> None:
    p = np.column_stack([np.arange(11) * 0.1001, np.zeros(11)])  # 10 cm steps, a hair more
    np.testing.assert_array_equal(decimate(p), p[::2])


def test_streaming_decimator_reset_and_non_finite() -> None:
    d = Decimator(0.5)
    assert d.push(0.0, 0.0)
    assert not d.push(0.1, 0.0)
    assert not d.push(math.nan, 9.0)
    assert d.push(0.6, 0.0)
    d.reset()
    assert d.push(0.6, 0.0)


def test_decimate_empty() -> None:
    assert decimate(np.zeros((0, 2))).shape == (0, 2)


def test_negative_spacing_refused() -> None:
    with pytest.raises(ValueError):
        Decimator(-0.1)
