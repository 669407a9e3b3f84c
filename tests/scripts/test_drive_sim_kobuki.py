"""``scripts/drive_sim_kobuki.py``: a pyserial client drives ``sim kobuki`` from outside."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_drives_the_simulator_through_an_unplug() -> None:
    env = {**os.environ, "PYTHONPATH": str(REPO / "src")}
    done = subprocess.run([sys.executable, str(REPO / "scripts" / "drive_sim_kobuki.py")],
                          capture_output=True, text=True, env=env, timeout=120, check=False)
    assert done.stdout.strip(), done.stderr[-3000:]
    report = json.loads(done.stdout)
    assert done.returncode == 0, report
    assert report["pose_moved"] and report["encoders_continuous"]
    assert all(t > 0 for t in report["ticks_while_unplugged"])
