"""Argument types shared by the command groups: numbers refused with a clear message.

argparse reports a type that raises :class:`argparse.ArgumentTypeError` as
``argument --flag: <message>`` and exits 2, which is what bad input must do. A number
must be finite, and no larger in magnitude than :data:`MAX_MAGNITUDE` (far beyond any
distance, time or angle here), so that nothing downstream overflows into Infinity.
"""

from __future__ import annotations

import argparse
import math

#: The largest magnitude a numeric argument may have (metres, seconds, degrees...).
MAX_MAGNITUDE = 1e6
#: Bounds of a simulated participant (``relloc simulate``, ``relloc demo``): a reaction
#: lag (s; negative leads) and an RMS pointing noise (deg) beyond these are no longer a
#: person pointing.
MAX_LAG_S = 5.0
MAX_NOISE_DEG = 90.0


def participant_problems(lag_s: float, noise_deg: float, seed: int) -> list[str]:
    """What is wrong with a simulated participant's flags (empty if nothing)."""
    problems = []
    if seed < 0:
        problems.append(f"--seed must be >= 0, got {seed}")
    if not abs(lag_s) <= MAX_LAG_S:
        problems.append(f"--lag must be within +-{MAX_LAG_S:g} s, got {lag_s:g}")
    if not 0.0 <= noise_deg <= MAX_NOISE_DEG:
        problems.append(f"--noise-deg must be in [0, {MAX_NOISE_DEG:g}], got {noise_deg:g}")
    return problems


def number(text: str) -> float:
    """A finite float of sensible magnitude (an argparse ``type``)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    if abs(value) > MAX_MAGNITUDE:
        raise argparse.ArgumentTypeError(
            f"{text!r} is too large (at most {MAX_MAGNITUDE:g} in magnitude)")
    return value


def positive(text: str) -> float:
    """A finite float > 0 (an argparse ``type``)."""
    value = number(text)
    if value <= 0.0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def non_negative(text: str) -> float:
    """A finite float >= 0 (an argparse ``type``)."""
    value = number(text)
    if value < 0.0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return value


def file_path(text: str) -> str:
    """A non-empty file path (an argparse ``type``)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must name a file, got an empty path")
    return text
