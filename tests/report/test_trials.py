"""Loading trials from recordings and from the published feedback data."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from laserturret.errors import RecordingError
from laserturret.report.trials import load_inputs

from .conftest import PUBLISHED_FEEDBACK, write_trials_recording


def _npz(path: Path, n: int = 4, samples: int = 5, drop: str | None = None,
         **override: np.ndarray) -> Path:
    arrays = {
        "user_id": np.array([3, 3, 4, 4][:n]),
        "target": np.tile([[2.0, 0.0, 0.0]], (n, 1)),
        "target_human": np.array([[2.0, -1.0, 0.0], [2.0, -1.0, 0.0], [2.0, 1.0, 0.0],
                                  [2.0, 0.0, 0.0]][:n]),
        **{f"p_{phase}_{c}": np.full((n, 3, samples), 1.5)
           for phase in ("moving", "pointing") for c in ("no_fdb", "fdb")},
    }
    arrays |= override
    if drop:
        del arrays[drop]
    np.savez(path, **arrays)  # type: ignore[arg-type]
    return path


def test_npz_rows_become_two_trials_each(tmp_path: Path) -> None:
    trials = load_inputs([_npz(tmp_path / "d.npz")])
    assert len(trials.pointing) == 8 and not trials.relloc
    first = trials.pointing[0]
    assert (first.participant, first.target_index, first.feedback) == (3, 0, False)
    assert first.points_m.shape == (10, 2)
    np.testing.assert_allclose(first.t_s[:2], [0.0, 0.02])
    assert trials.pointing[2].repetition == 1  # participant 3, the same target again
    assert {t.target_index for t in trials.pointing} == {0, 1, 2}


def test_npz_missing_arrays_are_named(tmp_path: Path) -> None:
    path = _npz(tmp_path / "d.npz", drop="p_pointing_fdb")
    with pytest.raises(RecordingError, match=r"d\.npz: .*missing arrays p_pointing_fdb"):
        load_inputs([path])


def test_npz_wrong_shape_is_named(tmp_path: Path) -> None:
    path = _npz(tmp_path / "d.npz", target_human=np.zeros((4, 2)))
    with pytest.raises(RecordingError, match=r"array target_human has shape \(4, 2\)"):
        load_inputs([path])


def test_recording_trials_read_back(tmp_path: Path) -> None:
    trials = load_inputs([write_trials_recording(tmp_path / "p1.mcap")])
    assert [t.feedback for t in trials.pointing] == [False, True]
    assert np.isnan(trials.pointing[0].points_m[10]).all()
    assert [t.position_index for t in trials.relloc] == [0, 1]
    assert trials.relloc[0].estimate_m is not None
    np.testing.assert_allclose(trials.relloc[0].estimate_m, [1.3, 1.4])


def test_other_files_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "notes.txt"
    path.write_text("hello")
    with pytest.raises(RecordingError, match=r"notes\.txt: neither an MCAP recording nor"):
        load_inputs([path])


@pytest.mark.skipif(not PUBLISHED_FEEDBACK.exists(), reason="published data not present")
def test_published_feedback_data_loads() -> None:
    trials = load_inputs([PUBLISHED_FEEDBACK])
    assert len(trials.pointing) == 130
    assert len({t.participant for t in trials.pointing}) == 10
    assert all(t.points_m.shape == (500, 2) for t in trials.pointing)
