"""``scripts/check_metawear_sdk.py``: the official SDK initialises the emulator (status 0).

Needs the SDK built outside the repository (the script fetches and builds it, minutes of
g++): set ``LASERTURRET_METAWEAR_SDK_WORK`` to its ``--work`` directory to run this.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "check_metawear_sdk.py"
WORK = os.environ.get("LASERTURRET_METAWEAR_SDK_WORK")


@pytest.mark.skipif(not WORK or not any(
    Path(WORK).glob("metawear-*/MetaWear-SDK-Cpp/dist/release/lib/*/libmetawear.so")),
    reason="the MetaWear SDK is not built (set LASERTURRET_METAWEAR_SDK_WORK)")
def test_official_sdk_initialises_the_emulator() -> None:
    spec = importlib.util.spec_from_file_location("check_metawear_sdk", SCRIPT)
    assert spec is not None and spec.loader is not None
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    assert WORK is not None
    lib, bindings = script.build(Path(WORK))
    report = script.check(lib, bindings)
    assert report["status"] == 0 and report["model"] == "MetaMotion R"
    assert report["unknown_commands"] == []
