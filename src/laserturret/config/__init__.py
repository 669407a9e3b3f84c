"""Configuration: validated once at start, then plain frozen objects.

Sources, highest priority first: environment variables ``LASERTURRET_<SECTION>__<KEY>``
(nested keys joined by ``__``, e.g. ``LASERTURRET_TURRET__HEIGHT_M=0.4``), then the
TOML file (``--config`` or ``LASERTURRET_CONFIG``), then the defaults, which equal
the shipped ``config.toml`` (all devices simulated). Unknown keys are errors, in the
file and in the environment.
"""

from __future__ import annotations

import json
import os
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar, Literal

from pydantic import BaseModel, Field, ValidationError, model_validator
from pydantic_settings import (
    BaseSettings,
    PydanticBaseSettingsSource,
    SettingsConfigDict,
    SettingsError,
)

from laserturret.config._model import Section
from laserturret.config.fleet import FleetConfig
from laserturret.config.geometry import (
    BodyConfig,
    DwellConfig,
    PointingConfig,
    TrajectoryConfig,
    TurretConfig,
    WallConfig,
)
from laserturret.config.imu import ImuConfig
from laserturret.config.laser import LaserConfig
from laserturret.config.mobile_base import MobileBaseConfig
from laserturret.config.relloc import RellocConfig
from laserturret.config.runtime import (
    ParticipantConfig,
    RecordConfig,
    RuntimeConfig,
    SimConfig,
)
from laserturret.config.servos import ServosConfig
from laserturret.errors import ConfigError

ENV_PREFIX = "LASERTURRET_"
ENV_CONFIG_FILE = "LASERTURRET_CONFIG"

__all__ = [
    "ENV_CONFIG_FILE",
    "ENV_PREFIX",
    "BodyConfig",
    "DwellConfig",
    "FleetConfig",
    "ImuConfig",
    "LaserConfig",
    "LoopConfig",
    "MobileBaseConfig",
    "ParticipantConfig",
    "PointingConfig",
    "RecordConfig",
    "RellocConfig",
    "RuntimeConfig",
    "ServosConfig",
    "Settings",
    "SimConfig",
    "TrajectoryConfig",
    "TurretConfig",
    "WallConfig",
    "load_settings",
]


class LoopConfig(Section):
    """The runtime tick and the event loop that runs it."""

    rate_hz: float = Field(50.0, gt=0.0, le=1000.0, description="tick rate")
    event_loop: Literal["uvloop", "asyncio"] = Field(
        "uvloop", description="uvloop (default) or the standard asyncio loop"
    )
    spin_ms: float = Field(
        1.0, ge=0.0, lt=20.0,
        description="yield to the loop for the last this-much before each tick's deadline "
                    "(timers wake at 1 ms granularity); 0: sleep all the way",
    )


class Settings(BaseSettings):
    """The whole resolved configuration."""

    model_config = SettingsConfigDict(
        env_prefix=ENV_PREFIX,
        env_nested_delimiter="__",
        extra="forbid",
        frozen=True,
    )

    loop: LoopConfig = LoopConfig()
    turret: TurretConfig = TurretConfig()
    body: BodyConfig = BodyConfig()
    pointing: PointingConfig = PointingConfig()
    trajectory: TrajectoryConfig = TrajectoryConfig()
    dwell: DwellConfig = DwellConfig()
    relloc: RellocConfig = RellocConfig()
    servos: ServosConfig = ServosConfig()
    mobile_base: MobileBaseConfig = MobileBaseConfig()
    imu: ImuConfig = ImuConfig()
    laser: LaserConfig = LaserConfig()
    runtime: RuntimeConfig = RuntimeConfig()
    sim: SimConfig = SimConfig()
    record: RecordConfig = RecordConfig()
    fleet: FleetConfig = FleetConfig()

    #: Whether ``LASERTURRET_*`` variables apply (not to a recorded config).
    environment: ClassVar[bool] = True

    @model_validator(mode="after")
    def _lead_in_range(self) -> Settings:
        if self.relloc.live_lead_m > self.turret.max_range_m:
            raise ValueError(f"relloc.live_lead_m ({self.relloc.live_lead_m} m) is beyond "
                             f"turret.max_range_m ({self.turret.max_range_m} m)")
        return self

    @classmethod
    def settings_customise_sources(
        cls,
        settings_cls: type[BaseSettings],
        init_settings: PydanticBaseSettingsSource,
        env_settings: PydanticBaseSettingsSource,
        dotenv_settings: PydanticBaseSettingsSource,
        file_secret_settings: PydanticBaseSettingsSource,
    ) -> tuple[PydanticBaseSettingsSource, ...]:
        # The file's contents arrive as init arguments (see load_settings), which
        # would outrank the environment; put the environment first instead.
        return (env_settings, init_settings) if cls.environment else (init_settings,)


class _RecordedSettings(Settings):
    """Settings from the given values alone: the environment is not consulted."""

    environment: ClassVar[bool] = False


def recorded_settings(values: dict[str, Any]) -> Settings:
    """Validate a configuration kept with a run (a recording's), without the environment:
    a ``LASERTURRET_*`` variable of today must not change what was recorded.

    Raises:
        pydantic.ValidationError: ``values`` is not a valid configuration.
    """
    return _RecordedSettings(**values)


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError as err:
        raise ConfigError(f"{path}: no such config file") from err
    except IsADirectoryError as err:
        raise ConfigError(f"{path}: is a directory, not a config file") from err
    except OSError as err:
        raise ConfigError(f"{path}: cannot read: {err.strerror}") from err
    except UnicodeDecodeError as err:
        # TOML is UTF-8 by definition: a file in another encoding (or a binary) is not it.
        raise ConfigError(f"{path}: not UTF-8 text (byte {err.start}: {err.reason}); "
                          "save it as UTF-8") from err
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML: {err}") from err


def _is_structured(annotation: Any) -> bool:
    """Whether a field takes a list or table (so an environment value must be JSON)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return True
    origin = typing.get_origin(annotation)
    if origin in (tuple, list, dict, set, frozenset):
        return True
    if origin in (typing.Union, types.UnionType):
        return any(_is_structured(a) for a in typing.get_args(annotation))
    return False


def _bad_json_env(environ: Mapping[str, str]) -> str | None:
    """The first ``LASERTURRET_*`` variable for a list/table key whose value is not JSON."""
    for key, value in sorted(environ.items()):
        if not key.startswith(ENV_PREFIX) or key == ENV_CONFIG_FILE:
            continue
        model: type[BaseModel] = Settings
        annotation: Any = None
        for part in key[len(ENV_PREFIX):].lower().split("__"):
            field = model.model_fields.get(part)
            if field is None:
                annotation = None
                break
            annotation = field.annotation
            if isinstance(annotation, type) and issubclass(annotation, BaseModel):
                model = annotation
        if annotation is None or not _is_structured(annotation):
            continue
        try:
            json.loads(value)
        except ValueError:
            dotted = key[len(ENV_PREFIX):].lower().replace("__", ".")
            return (f"environment variable {key}={value!r}: {dotted} is a list or table, "
                    "so its value must be JSON, e.g. [0.0, 1.0, 0.0] or {\"key\": 1}")
    return None


def _check_env_keys(environ: Mapping[str, str]) -> None:
    """Refuse ``LASERTURRET_*`` variables that name no section (pydantic ignores them)."""
    sections = set(Settings.model_fields)
    for key in environ:
        if not key.startswith(ENV_PREFIX) or key == ENV_CONFIG_FILE:
            continue
        section = key[len(ENV_PREFIX):].split("__", 1)[0].lower()
        if section not in sections:
            raise ConfigError(f"environment variable {key}: unknown section {section!r}")


def _describe(err: ValidationError, origin: str) -> str:
    lines = [f"{origin}: invalid configuration"]
    for e in err.errors():
        key = ".".join(str(p) for p in e["loc"])
        reason = "unknown key" if e["type"] == "extra_forbidden" else e["msg"]
        lines.append(f"  {key}: {reason} (got {e['input']!r})")
    return "\n".join(lines)


def load_settings(path: str | Path | None = None) -> Settings:
    """Load, merge and validate the configuration.

    Args:
        path: TOML file; ``None`` falls back to ``$LASERTURRET_CONFIG``, then to the
            defaults alone.

    Raises:
        ConfigError: unreadable file, bad TOML, unknown key or invalid value; the
            message names the file and the dotted key.
    """
    if path is None and os.environ.get(ENV_CONFIG_FILE):
        path = os.environ[ENV_CONFIG_FILE]
    data = _read_toml(Path(path)) if path is not None else {}
    _check_env_keys(os.environ)
    origin = str(path) if path is not None else "defaults"
    try:
        return Settings(**data)
    except ValidationError as err:
        raise ConfigError(_describe(err, origin + " + environment")) from err
    except SettingsError as err:
        raise ConfigError(_bad_json_env(os.environ) or f"environment: {err}") from err
