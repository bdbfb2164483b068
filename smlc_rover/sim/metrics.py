"""Figures of merit of a closed-loop run, computed from its columns (pure)."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x * x))) if len(x) else math.nan


def _final(x: np.ndarray) -> float | None:
    return None if len(x) == 0 or not np.isfinite(x[-1]) else float(x[-1])


def _growth(t: np.ndarray, x: np.ndarray, window: float) -> float | None:
    """Relative growth of x over the last `window` seconds (None if x is not reported)."""
    if len(x) == 0 or not np.all(np.isfinite(x)):
        return None
    start = x[np.searchsorted(t, t[-1] - window)]
    return float((x[-1] - start) / abs(start)) if start != 0 else None


def compute_metrics(cols: Mapping[str, np.ndarray], duration: float, wall_s: float) -> dict:
    """The `simulate --json` figures. "late" is t >= duration / 3.

    The error is the true spacing error (e_true when present, else the controller's e).
    """
    t = cols["t"]
    e = cols["e_true"] if "e_true" in cols else cols["e"]
    late = t >= duration / 3.0
    uc, un, u = cols["u_c"], cols["u_n"], cols["u"]
    mean_uc, mean_un = float(np.mean(np.abs(uc[late]))), float(np.mean(np.abs(un[late])))
    share = mean_uc / (mean_uc + mean_un) if mean_uc + mean_un > 0 else math.nan
    gap = cols["gap"]
    after_start = t > 0
    jerk = cols.get("ego_jerk", np.zeros(0))
    steps = len(t)
    metrics: dict = {
        "rms_error": _rms(e),
        "rms_error_late": _rms(e[late]),
        "max_abs_error_late": float(np.max(np.abs(e[late]))),
        "uc_share_late": share,
        "min_gap_m": float(np.min(gap[after_start])) if np.any(after_start) else math.nan,
        "collided": bool(np.any(gap[after_start] < 0.0)),
        "k_final": _final(cols["k"]),
        "alpha_final": _final(cols["alpha"]),
        "q_final": _final(cols["q"]),
        "k_growth_last_10s": _growth(t, cols["k"], 10.0),
        "alpha_growth_last_10s": _growth(t, cols["alpha"], 10.0),
        "control_effort": float(np.mean(u * u)),
        "max_abs_jerk": float(np.max(np.abs(jerk))) if len(jerk) else math.nan,
        "saturated_fraction": float(np.mean(cols["saturated"])),
        "steps": steps,
        "wall_s": wall_s,
        "realtime_factor": duration / wall_s if wall_s > 0 else math.inf,
    }
    if not np.all(np.isfinite(gap[after_start])):
        metrics["collided"] = None  # a gap that left the finite range says nothing either way
    metrics["null_reasons"] = null_reasons(metrics, cols, e, late)
    return metrics


def null_reasons(
    metrics: Mapping[str, object], cols: Mapping[str, np.ndarray], e: np.ndarray, late: np.ndarray
) -> dict[str, str]:
    """Why each figure that JSON would print as null is missing (empty when none is)."""

    def missing(value: object) -> bool:
        return value is None or (isinstance(value, float) and not math.isfinite(value))

    diverged = "the run diverged: its states left the finite range"
    by_source = {
        "rms_error": (e, "spacing error"),
        "rms_error_late": (e[late], "spacing error"),
        "max_abs_error_late": (e[late], "spacing error"),
        "min_gap_m": (cols["gap"], "gap"),
        "collided": (cols["gap"], "gap"),
        "max_abs_jerk": (cols.get("ego_jerk", np.zeros(0)), "ego jerk"),
        "uc_share_late": (cols["u"][late], "command"),
    }
    for name in ("k", "alpha", "q"):
        by_source[f"{name}_final"] = (cols[name], name)
        by_source[f"{name}_growth_last_10s"] = (cols[name], name)
    reasons = {}
    for key, value in metrics.items():
        if not missing(value) or key not in by_source:
            continue
        source, what = by_source[key]
        if len(source) == 0:
            reasons[key] = f"no {what} samples in the window"
        elif np.all(np.isnan(source)):
            reasons[key] = f"this controller does not report {what}"
        elif not np.all(np.isfinite(source)):
            reasons[key] = diverged
        else:
            reasons[key] = f"undefined for this run's {what} (e.g. it starts at 0 or stays 0)"
    if "realtime_factor" in metrics and missing(metrics["realtime_factor"]):
        reasons["realtime_factor"] = "the run took no measurable wall time"
    return reasons
