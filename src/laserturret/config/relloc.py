"""Configuration of relative localization."""

from __future__ import annotations

from pydantic import Field

from laserturret.config._model import Section


class RellocConfig(Section):
    """Relloc acceptance and solver settings."""

    threshold_deg: float = Field(10.0, gt=0.0, description="accept below this mean angle")
    min_pairs: int = Field(50, ge=5)
