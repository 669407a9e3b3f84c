"""Editing a config file: comments kept, invalid edits refused with the file untouched."""

from __future__ import annotations

from pathlib import Path

import pytest

from laserturret.cli.config_file import update_file
from laserturret.errors import ConfigError

TEXT = """# my robot
[turret]
height_m = 0.30   # measured with the tape, 2026-12-01

[servos.pan]      # the bracket on the left
id = 1
"""


def test_values_change_and_comments_stay(tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text(TEXT)
    settings = update_file(cfg, {"turret.height_m": 0.325, "servos.pan.zero_offset_deg": 1.5,
                                 "imu.address": "C8:4B:AA:00:00:01"})
    text = cfg.read_text()
    assert "height_m = 0.325   # measured with the tape, 2026-12-01" in text
    assert "[servos.pan]      # the bracket on the left" in text
    assert settings.servos.pan.zero_offset_deg == 1.5
    assert settings.imu.address == "C8:4B:AA:00:00:01"


@pytest.mark.parametrize(("values", "message"), [
    ({"turret.height_m": -1.0}, "turret.height_m"),
    ({"servos.pan.zero_offset_deg": 170.0}, "servos.pan.max_deg: maps to servo tick"),
    ({"turret.bogus": 1}, "turret.bogus: unknown key"),
])
def test_an_invalid_edit_names_the_key_and_writes_nothing(tmp_path: Path, values: dict[str, float],
                                                          message: str) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text(TEXT)
    with pytest.raises(ConfigError, match=message):
        update_file(cfg, values)
    assert cfg.read_text() == TEXT
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.toml"]


def test_a_broken_file_is_refused(tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text("[turret\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        update_file(cfg, {"turret.height_m": 0.3})
    with pytest.raises(ConfigError, match="no such config file"):
        update_file(tmp_path / "missing.toml", {"turret.height_m": 0.3})


def test_a_key_through_a_value_is_refused(tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text(TEXT)
    with pytest.raises(ConfigError, match="height_m is not a table"):
        update_file(cfg, {"turret.height_m.x": 1})
