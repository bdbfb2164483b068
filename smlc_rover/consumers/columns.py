"""Telemetry samples as the run columns of `simulate --csv`, so `plot_run` draws both alike."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from smlc_rover.consumers.plots import REGIME_COLUMN

# telemetry field -> simulate column (smlc_rover.sim.closed_loop.COLUMNS)
TELEMETRY_TO_COLUMN: dict[str, str] = {
    "time": "t",
    "lead_position": "lead_x",
    "lead_speed": "lead_v",
    "lead_accel": "lead_a",
    "ego_position": "ego_x",
    "ego_speed": "ego_v",
    "ego_accel": "ego_a",
    "gap": "gap",
    "e": "e",
    "e_dot": "e_dot",
    "e_ddot": "e_ddot",
    "s": "s",
    "u": "u",
    "u_c": "u_c",
    "u_n": "u_n",
    "throttle": "throttle",
    "k": "k",
    "alpha": "alpha",
    "q": "q",
    "saturated": "saturated",
}

# In cruise, e is a speed error (m/s): kept out of the spacing-error column (m).
_SPACING_ONLY = ("e", "e_dot", "e_ddot", "s")


def _number(value: Any) -> float:
    """A JSON value as a float column entry: null is NaN, booleans are 0 or 1."""
    return float("nan") if value is None else float(value)


def _regime(value: Any) -> float:
    """A sample's regime as the plot's regime column: 1 cruise, 0 follow, NaN unknown."""
    return {"cruise": 1.0, "follow": 0.0}.get(value, float("nan"))


def samples_to_columns(samples: Sequence[dict[str, Any]]) -> dict[str, np.ndarray]:
    """One column per mapped field, one row per sample, and the regime column (REGIME_COLUMN);
    spacing-error columns are NaN in cruise."""
    cols = {
        column: np.array([_number(s.get(field)) for s in samples], dtype=float)
        for field, column in TELEMETRY_TO_COLUMN.items()
    }
    cols[REGIME_COLUMN] = np.array([_regime(s.get("regime")) for s in samples], dtype=float)
    cruise = np.array([s.get("regime") == "cruise" for s in samples], dtype=bool)
    for column in _SPACING_ONLY:
        cols[column][cruise] = np.nan
    return cols


def last_run(samples: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The samples after the last restart (a decrease of `seq`): one service run, in order."""
    start = 0
    for i in range(1, len(samples)):
        if samples[i]["seq"] <= samples[i - 1]["seq"]:
            start = i
    return list(samples[start:])
