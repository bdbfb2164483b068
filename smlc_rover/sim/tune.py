"""Reproducible PID tuning on the nominal paper-acc run: grid search, then coordinate refinement.

The cost is the run's rms spacing error over the whole 60 s (a non-finite result costs
infinity). Refinement keeps each gain within its grid's range, so the integral action
the disturbance needs is never tuned away. Deterministic: no noise, fixed grids and factors.
"""

from __future__ import annotations

import itertools
import math

from smlc_rover.sim.closed_loop import simulate
from smlc_rover.sim.config import build_run_config
from smlc_rover.sim.metrics import compute_metrics

GRID_KP = (10.0, 30.0, 100.0, 300.0)
GRID_KI = (1.0, 3.0, 10.0, 30.0, 100.0)  # integral action is needed against the disturbance
GRID_KD = (10.0, 30.0, 100.0, 300.0)
REFINE_FACTORS = (1.5, 1.2, 1.05)


def pid_cost(kp: float, ki: float, kd: float) -> float:
    """rms spacing error of the PID with these gains on nominal paper-acc."""
    config = build_run_config(
        "paper-acc",
        [
            "controller.kind=pid",
            f"controller.pid.kp={kp}",
            f"controller.pid.ki={ki}",
            f"controller.pid.kd={kd}",
        ],
    )
    record = simulate(config)
    cost = compute_metrics(record.columns, config.duration, record.wall_s)["rms_error"]
    return cost if math.isfinite(cost) else math.inf


def tune_pid() -> dict[str, float]:
    """Best (kp, ki, kd) on the grid, refined one gain at a time by shrinking factors."""
    grids = (GRID_KP, GRID_KI, GRID_KD)
    best = min(itertools.product(*grids), key=lambda g: pid_cost(*g))
    gains, cost = list(best), pid_cost(*best)
    for factor in REFINE_FACTORS:
        improved = True
        while improved:
            improved = False
            for i in range(3):
                for scale in (factor, 1.0 / factor):
                    trial = list(gains)
                    trial[i] = min(max(grids[i]), max(min(grids[i]), gains[i] * scale))
                    if trial[i] == gains[i]:
                        continue
                    trial_cost = pid_cost(*trial)
                    if trial_cost < cost:
                        gains, cost, improved = trial, trial_cost, True
    return {"kp": round(gains[0], 3), "ki": round(gains[1], 3), "kd": round(gains[2], 3), "rms_error": cost}
