"""Configuration: defaults, the shipped file, environment overrides, clear errors."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from laserturret.config import Settings, load_settings
from laserturret.errors import ConfigError

REPO = Path(__file__).resolve().parents[2]


def test_shipped_config_equals_defaults() -> None:
    assert load_settings(REPO / "config.toml") == Settings()


def test_shipped_config_sets_every_default_key() -> None:
    data = tomllib.loads((REPO / "config.toml").read_text())
    for section, model in Settings.model_fields.items():
        assert section in data, section
        default = model.default
        required = {k for k, v in type(default).model_fields.items() if v.default is not None}
        assert required <= set(data[section]), (section, required - set(data[section]))


def test_unknown_key_in_file_is_named(tmp_path: Path) -> None:
    f = tmp_path / "c.toml"
    f.write_text("[turret]\nheigth_m = 0.3\n")
    with pytest.raises(ConfigError, match=r"turret\.heigth_m: unknown key"):
        load_settings(f)


def test_invalid_value_is_named(tmp_path: Path) -> None:
    f = tmp_path / "c.toml"
    f.write_text("[turret]\nheight_m = -1\n")
    with pytest.raises(ConfigError, match=r"turret\.height_m: Input should be greater than 0"):
        load_settings(f)


def test_bad_toml_names_the_file(tmp_path: Path) -> None:
    f = tmp_path / "c.toml"
    f.write_text("[turret\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_settings(f)


def test_missing_file() -> None:
    with pytest.raises(ConfigError, match="no such config file"):
        load_settings("/nonexistent/laserturret.toml")


def test_environment_overrides_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    f = tmp_path / "c.toml"
    f.write_text("[turret]\nheight_m = 0.5\n")
    assert load_settings(f).turret.height_m == 0.5
    monkeypatch.setenv("LASERTURRET_TURRET__HEIGHT_M", "0.4")
    assert load_settings(f).turret.height_m == 0.4


def test_environment_names_config_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    f = tmp_path / "c.toml"
    f.write_text("[loop]\nrate_hz = 25.0\n")
    monkeypatch.setenv("LASERTURRET_CONFIG", str(f))
    assert load_settings().loop.rate_hz == 25.0


def test_unknown_environment_section_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("LASERTURRET_TURRETT__HEIGHT_M", "0.4")
    with pytest.raises(ConfigError, match="LASERTURRET_TURRETT__HEIGHT_M"):
        load_settings()


def test_unknown_environment_key_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("LASERTURRET_TURRET__HEIGHTM", "0.4")
    with pytest.raises(ConfigError, match=r"turret\.heightm: unknown key"):
        load_settings()


def test_tilt_limits_must_be_ordered(tmp_path: Path) -> None:
    f = tmp_path / "c.toml"
    f.write_text("[turret]\ntilt_min_deg = 50.0\ntilt_max_deg = 40.0\n")
    with pytest.raises(ConfigError, match="tilt_min_deg must be below tilt_max_deg"):
        load_settings(f)


def test_nested_table_override_from_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("LASERTURRET_SERVOS__PAN__ZERO_OFFSET_DEG", "2.5")
    s = load_settings()
    assert s.servos.pan.zero_offset_deg == 2.5
    assert s.servos.tilt == Settings().servos.tilt


def test_settings_are_frozen() -> None:
    s = Settings()
    with pytest.raises(ValueError, match="frozen"):
        s.turret.height_m = 1.0  # type: ignore[misc]
