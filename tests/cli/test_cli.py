"""The command line: help, config check, exit codes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from laserturret.cli import COMMAND_MODULES, build_parser, main, relloc_demo
from laserturret.config import Settings
from laserturret.config.imu import ImuConfig
from laserturret.devices.dynamixel.driver import DynamixelServoBus
from laserturret.devices.metawear.client import MetaWearImu, create_imu
from laserturret.devices.mobile_base import create_mobile_base


def test_help_lists_every_command_group(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = " ".join(capsys.readouterr().out.split())  # argparse wraps long help lines
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    helps = {c.dest: c.help for c in sub._choices_actions}  # type: ignore[attr-defined]
    assert len(helps) >= len(COMMAND_MODULES)
    for name, text in helps.items():
        assert text, f"{name} has no one-line help"
        assert name in out and text in out


def test_config_check_prints_resolved(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["config", "check"]) == 0
    resolved = json.loads(capsys.readouterr().out)
    assert resolved["turret"]["offset_m"] == 0.075


def test_config_check_bad_key_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "c.toml"
    f.write_text("[servos]\nbaudrat = 1\n")
    assert main(["config", "check", str(f)]) == 2
    assert "servos.baudrat: unknown key" in capsys.readouterr().err


# --- a device that fails to start: exit 3, the message names it -------------------------


def _no_such_port(tmp_path: Path) -> str:
    return str(tmp_path / "ttyNOTHERE")


def test_servo_bus_on_a_missing_port_exits_3(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    port = _no_such_port(tmp_path)
    # The demo's servo bus is the real Dynamixel driver on a port that is not there.
    monkeypatch.setattr(relloc_demo, "create_servo_bus",
                        lambda cfg: DynamixelServoBus(cfg, port=port))
    assert main(["relloc", "demo"]) == 3
    err = capsys.readouterr().err
    assert "device failed to start" in err and port in err and "Traceback" not in err


def test_imu_that_is_not_there_exits_3(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    address = "C0:FF:EE:00:00:01"

    def real_board(cfg: ImuConfig, **_: object) -> MetaWearImu:
        # The BLE backend for a board that does not advertise (or no Bluetooth at all).
        return create_imu(cfg.model_copy(update={"backend": "metawear", "address": address,
                                                 "scan_timeout_s": 0.2}))

    monkeypatch.setattr(relloc_demo, "create_imu", real_board)
    assert main(["relloc", "demo"]) == 3
    err = capsys.readouterr().err
    assert "device failed to start" in err and address in err and "Traceback" not in err


def test_mobile_base_on_a_missing_port_exits_3(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    # No command drives the base yet (the daemon will): start the configured base
    # inside a command, as the daemon will, and check how the CLI reports it.
    port = _no_such_port(tmp_path)

    async def start_base(settings: Settings, *_: object) -> dict[str, object]:
        base = create_mobile_base(settings.mobile_base.model_copy(
            update={"backend": "kobuki", "port": port}))
        await base.start()
        raise AssertionError("the base started on a missing port")

    monkeypatch.setattr(relloc_demo, "_run", start_base)
    assert main(["relloc", "demo"]) == 3
    err = capsys.readouterr().err
    assert "device failed to start" in err and port in err and "Traceback" not in err
