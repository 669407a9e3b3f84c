"""The command line: help, config check, exit codes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from laserturret.cli import COMMAND_MODULES, build_parser, main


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
