"""Recordings of short simulated runs, made once per session (each takes 5-15 s)."""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Any

import pytest

from laserturret.config import Settings
from laserturret.runtime.daemon import Daemon, RunOptions, RunReport
from laserturret.runtime.loop import run

#: A demo in the tests: a shorter shape and dwell, a quicker base, goals nearer.
FAST: dict[str, dict[str, Any]] = {
    "trajectory": {"duration_s": 3.0},
    "dwell": {"samples": 75},
    "mobile_base": {"max_speed_mps": 0.35, "max_omega_radps": 2.0},
    "sim": {"participant": {"goal_min_m": 1.0, "goal_max_m": 1.6}},
    "runtime": {"goal_timeout_s": 90.0, "reconnect_timeout_s": 60.0},
}


def record_run(path: Path, demo: str, seed: int, **options: Any) -> RunReport:
    """Run ``demo`` (with ``options`` of :class:`RunOptions`) on the simulated world with
    :data:`FAST` settings, recording to ``path``."""
    async def main() -> RunReport:
        daemon = Daemon(Settings(**FAST),
                        RunOptions(demo, seed=seed, record=str(path), **options))
        return await daemon.run(asyncio.Event())

    return run(main(), "asyncio")


@pytest.fixture(scope="session")
def go_to_goal_recording(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, RunReport]:
    """A recorded go-to-goal run and its summary."""
    path = tmp_path_factory.mktemp("replay") / "go-to-goal.mcap"
    report = record_run(path, "go-to-goal", seed=3)
    assert report.success, report.as_dict()
    return path, report


@pytest.fixture(scope="session")
def draw_recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A recorded draw run, of a circle (not the default shape)."""
    path = tmp_path_factory.mktemp("replay") / "draw.mcap"
    report = record_run(path, "draw", seed=2, shape="circle")
    assert report.success, report.as_dict()
    return path
