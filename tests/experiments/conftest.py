"""Short protocols for the experiment tests: fewer trials and places, short phases and
countdowns, a shorter relloc shape; the protocol and the participants are unchanged."""

from __future__ import annotations

from laserturret.config import Settings

#: A quicker relloc shape (the daemon tests use the same).
FAST_SETTINGS = Settings(trajectory={"duration_s": 3.0})  # type: ignore[arg-type]
