"""The report as one self-contained HTML page: figures inlined as base64 PNG, no
scripts, no style sheets or fonts from the network."""

from __future__ import annotations

import base64
import html
from collections.abc import Mapping, Sequence
from typing import Any

from laserturret import __version__

_STYLE = """
body { font-family: sans-serif; max-width: 1100px; margin: 2em auto; color: #222; }
table { border-collapse: collapse; margin: 1em 0; }
td, th { border: 1px solid #bbb; padding: 0.3em 0.8em; text-align: left; }
th { background: #eee; }
img { max-width: 100%; border: 1px solid #ddd; margin: 0.5em 0 1.5em; }
"""

#: Rows of the tables: summary key, label, unit factor, unit.
_FEEDBACK_ROWS = (
    ("pointing_participants", "participants", 1.0, ""),
    ("pointing_trials_no_feedback", "trials without feedback", 1.0, ""),
    ("pointing_trials_feedback", "trials with feedback", 1.0, ""),
    ("median_final_distance_no_feedback_m", "median final distance, no feedback", 1.0, "m"),
    ("median_final_distance_feedback_m", "median final distance, feedback", 1.0, "m"),
    ("mean_hold_distance_no_feedback_m", "mean distance while holding, no feedback", 1.0, "m"),
    ("mean_hold_distance_feedback_m", "mean distance while holding, feedback", 1.0, "m"),
)
_RELLOC_ROWS = (
    ("relloc_participants", "participants", 1.0, ""),
    ("relloc_trials", "trials", 1.0, ""),
    ("relloc_accepted", "accepted by relloc", 1.0, ""),
    ("relloc_estimated", "with an estimate", 1.0, ""),
    ("relloc_mean_error_m", "mean_distance_error", 100.0, "cm"),
    ("relloc_mean_abs_x_error_m", "mean_x_error", 100.0, "cm"),
    ("relloc_mean_abs_y_error_m", "mean_y_error", 100.0, "cm"),
    ("relloc_mean_abs_yaw_error_deg", "mean yaw error", 1.0, "deg"),
    ("relloc_median_residual_deg", "median residual", 1.0, "deg"),
)


def _table(summary: Mapping[str, Any], rows: Sequence[tuple[str, str, float, str]]) -> str:
    cells = []
    for key, label, factor, unit in rows:
        value = summary.get(key)
        if value is None:
            shown = "n/a"
        elif isinstance(value, int) and not unit:
            shown = str(value)
        else:
            shown = f"{value * factor:.2f} {unit}".strip()
        cells.append(f"<tr><th>{html.escape(label)}</th><td>{shown}</td></tr>")
    return "<table>" + "".join(cells) + "</table>"


def render_page(summary: Mapping[str, Any], images: Sequence[tuple[str, bytes]]) -> str:
    """The page: headline tables, then each (title, PNG bytes) figure."""
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        "<title>laserturret experiment report</title>",
        f"<style>{_STYLE}</style></head><body>",
        "<h1>laserturret experiment report</h1>",
        f"<p>laserturret {html.escape(__version__)}; inputs: ",
        ", ".join(f"<code>{html.escape(s)}</code>" for s in summary.get("inputs", [])),
        "</p>",
    ]
    if "median_final_distance_feedback_m" in summary:
        parts += ["<h2>Pointing feedback (thesis 4.1)</h2>", _table(summary, _FEEDBACK_ROWS)]
    if "relloc_trials" in summary:
        parts += ["<h2>Relloc (thesis 4.2.3)</h2>",
                  "<p>Errors between where the user stood and the estimate; x and y errors "
                  "are means of absolute differences.</p>",
                  _table(summary, _RELLOC_ROWS)]
    for title, png in images:
        data = base64.b64encode(png).decode("ascii")
        parts += [f"<h3>{html.escape(title)}</h3>",
                  f"<img alt='{html.escape(title)}' src='data:image/png;base64,{data}'>"]
    parts.append("</body></html>")
    return "\n".join(parts)
