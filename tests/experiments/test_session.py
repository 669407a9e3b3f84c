"""A session stopped in the middle: the robot is left safe, the recording readable, and
the experiment goes no further."""

from __future__ import annotations

import asyncio
from pathlib import Path

from laserturret.experiments import pointing_feedback as pf
from laserturret.experiments.runner import ExperimentOptions, run_experiment
from laserturret.record import channels as ch
from laserturret.record import open_recording

from .conftest import FAST_SETTINGS


async def test_a_stop_ends_the_experiment_safely(tmp_path: Path) -> None:
    stop = asyncio.Event()
    options = pf.PointingOptions(targets=1, repetitions=1, phase_s=5.0, countdown_s=0.2)
    first = tmp_path / "pointing-feedback-p01.mcap"

    async def stop_during_the_first_trial() -> None:
        while not first.exists():
            await asyncio.sleep(0.05)
        await asyncio.sleep(2.0)  # somewhere in start-up, countdown or the first trial
        stop.set()

    stopper = asyncio.ensure_future(stop_during_the_first_trial())
    report = await run_experiment(FAST_SETTINGS, pf.NAME, options,
                                  ExperimentOptions(3, seed=1, out_dir=tmp_path), stop)
    await stopper
    (session,) = report.sessions  # participants 2 and 3 never started
    assert not report.completed and not session.completed
    assert session.reason == "stopped by signal"
    assert session.shutdown is not None and session.shutdown.base_stopped
    assert session.shutdown.laser_off and session.shutdown.turret_parked
    assert session.recording_status == "closed"
    with open_recording(first) as rec:
        assert list(rec.messages(ch.POINTING_FEEDBACK_TRIAL)) == []
    assert not (tmp_path / "pointing-feedback-p02.mcap").exists()
