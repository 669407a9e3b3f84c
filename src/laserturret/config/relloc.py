"""Configuration of relative localization (pairing, solver, acceptance)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from laserturret.config._model import Section

#: The nearest a leading dot may be (m): the Kobuki's radius (0.176 m) and a margin.
MIN_LIVE_LEAD_M = 0.3


class RellocConfig(Section):
    """Relloc acceptance, pairing and solver settings (see ``docs/relloc.md``)."""

    threshold_deg: float = Field(10.0, gt=0.0, description="accept below this mean angle")
    min_pairs: int = Field(50, ge=5)
    min_span_deg: float = Field(
        8.0, ge=0.0, lt=180.0, description="degenerate if the dots span less, seen from the eyes"
    )
    loss: Literal["linear", "soft_l1", "cauchy"] = Field(
        "cauchy", description="robust loss on the per-pair angle"
    )
    loss_scale_deg: float = Field(4.0, gt=0.0, description="angle where the loss turns robust")
    outlier_deg: float = Field(
        20.0, gt=0.0, description="pairs farther than this from the fit count as outliers"
    )
    yaw_grid: int = Field(36, ge=4, le=720, description="yaw samples for the closed-form starts")
    starts: int = Field(3, ge=1, le=16, description="best grid starts refined by the solver")
    max_iterations: int = Field(40, ge=1, le=1000)
    lag_min_s: float = Field(-0.3, ge=-2.0, le=0.0, description="most the user may lead")
    lag_max_s: float = Field(0.6, ge=0.0, le=2.0, description="most the user may trail")
    lag_alpha: float = Field(
        0.01, gt=0.0, lt=0.5, description="F-test level a lag must pass to be kept"
    )
    lag_effective_fraction: float = Field(
        0.1, gt=0.0, le=1.0, description="independent fraction of pairs (arm motion is smooth)"
    )
    pitch_offset_max_deg: float = Field(
        15.0, ge=0.0, le=45.0,
        description="largest vertical pointing offset of a person, estimated with the pose; 0: off",
    )
    max_abs_tz_m: float = Field(
        1.0, gt=0.0, description="reject a turret frame farther above or below the floor"
    )
    max_range_m: float = Field(
        7.0, gt=0.0, description="reject fitted dots farther from the person than this"
    )
    max_sigma_m: float = Field(
        0.5, gt=0.0, description="reject an estimate whose position sigma is larger"
    )
    body_sigma_m: float = Field(
        0.1, ge=0.0, le=1.0,
        description="where a person's rays meet, per axis, relative to the vertical through "
        "the eyes (body model error no number of pairs reduces), metres",
    )
    origin_height_sigma_m: float = Field(
        0.1, ge=0.0, le=1.0,
        description="SD of the prior on the height the person points from, centred on the "
        "[body] model's eye (or shoulder) height; estimated with tz held; 0: not estimated",
    )
    correct_rays: bool = Field(
        False, description="after an accepted relloc (tz held), raise the person's later rays "
        "by its pitch offset and start them at its origin height, as the fit did (off: in "
        "follow-arm it left a dot out of reach, docs/daemon.md)",
    )
    lag_halves: bool = Field(
        True, description="a lag must also pass its F-test on each half of the pairs",
    )
    buffer_capacity: int = Field(1024, ge=16, le=1_000_000, description="ring size per stream")
    max_gap_s: float = Field(0.1, gt=0.0, description="no pair across a longer gap in dots")
    early_stop: bool = Field(
        True, description="end the shape once the streaming estimate is usable and settled")
    max_loops: int = Field(
        3, ge=1, le=20, description="shapes drawn at most while the estimate is not usable")
    settle_s: float = Field(
        1.0, gt=0.0, le=10.0, description="the estimate must stay usable this long to stop early")
    settle_m: float = Field(
        0.05, gt=0.0, description="... moving less than this (position, metres) meanwhile")
    settle_deg: float = Field(2.0, gt=0.0, description="... and turning less than this (yaw)")
    trigger: Literal["button", "residual"] = Field(
        "button", description="start relloc on a button press, or when a person follows "
        "the turret's pattern (IROS 2019: the residual stays low)")
    trigger_window_s: float = Field(
        5.5, ge=2.0, le=30.0, description="sliding window of the residual trigger (s)")
    trigger_residual_deg: float = Field(
        10.0, gt=0.0, description="the trigger's residual must stay below this")
    trigger_hold_s: float = Field(3.0, gt=0.0, description="... for this long (s)")
    live_lead_m: float = Field(
        0.0, ge=0.0, le=5.0, description="while the base drives (go-to-goal, follow-trajectory), "
        "hold the dot this far ahead of the turret in base_frame instead of on the goal, and "
        "keep the relloc estimate live on the rays of a person who follows it; 0: the dot "
        "marks the goal (thesis)")

    @model_validator(mode="after")
    def _lag_range(self) -> RellocConfig:
        if self.lag_min_s > self.lag_max_s:
            raise ValueError("lag_min_s must not exceed lag_max_s")
        if 0.0 < self.live_lead_m < MIN_LIVE_LEAD_M:
            raise ValueError(f"live_lead_m must be 0 (off) or at least {MIN_LIVE_LEAD_M} m: "
                             "nearer, the dot is under the robot, out of the person's sight")
        return self
