"""Reproducible PID tuning on the nominal paper-acc run: grid search, then coordinate refinement.

The cost is the run's rms spacing error over the whole 60 s; a collision or a non-finite
result costs infinity. Deterministic: no noise, fixed grids, fixed refinement factors.
"""

from __future__ import annotations

import itertools
import math

from smlc_rover.sim.closed_loop import simulate
from smlc_rover.sim.config import build_run_config
from smlc_rover.sim.metrics import compute_metrics

GRID_KP = (5.0, 10.0, 20.0, 40.0, 80.0)
GRID_KI = (0.0, 1.0, 3.0, 10.0)
GRID_KD = (5.0, 10.0, 20.0, 40.0, 80.0)
REFINE_FACTORS = (1.5, 1.2, 1.05)


def pid_cost(kp: float, ki: float, kd: float) -> float:
    """rms spacing error of the PID with these gains on nominal paper-acc."""
    config = build_run_config(
        "paper-acc", ["controller.kind=pid", f"controller.pid.kp={kp}",
                      f"controller.pid.ki={ki}", f"controller.pid.kd={kd}"]
    )
    record = simulate(config)
    cost = compute_metrics(record.columns, config.duration, record.wall_s)["rms_error"]
    return cost if math.isfinite(cost) else math.inf


def tune_pid() -> dict[str, float]:
    """Best (kp, ki, kd) on the grid, refined one gain at a time by shrinking factors."""
    best = min(itertools.product(GRID_KP, GRID_KI, GRID_KD), key=lambda g: pid_cost(*g))
    gains, cost = list(best), pid_cost(*best)
    for factor in REFINE_FACTORS:
        improved = True
        while improved:
            improved = False
            for i in range(3):
                for scale in (factor, 1.0 / factor):
                    trial = list(gains)
                    trial[i] = gains[i] * scale
                    trial_cost = pid_cost(*trial)
                    if trial_cost < cost:
                        gains, cost, improved = trial, trial_cost, True
    return {"kp": round(gains[0], 3), "ki": round(gains[1], 3), "kd": round(gains[2], 3),
            "rms_error": cost}
