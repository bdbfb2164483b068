"""Offline closed loop: plant and lead from `sitl`, the core's estimator, spacing policy and
controller, stepped at the control period in-process. The same pieces run in the service.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from sitl.noise import SnrNoise
from sitl.plant import LongitudinalVehicle, Plant, Scenario2Plant
from sitl.scenarios import LeadTrajectory, get_scenario
from smlc_rover.core.controller import Controller, make_controller
from smlc_rover.core.estimator import KinematicFilter
from smlc_rover.core.types import Kinematics, Measurement
from smlc_rover.sim.config import RunConfig

COLUMNS = (
    "t", "lead_x", "lead_v", "lead_a", "ego_x", "ego_v", "ego_a", "ego_jerk", "gap",
    "e_true", "e", "e_dot", "e_ddot", "s", "u", "u_c", "u_n", "throttle", "k", "alpha", "q",
    "saturated",
)


@dataclass
class RunRecord:
    """Every step of a run as columns (see COLUMNS), and the wall time it took."""

    config: RunConfig
    columns: dict[str, np.ndarray]
    wall_s: float


def make_plant(config: RunConfig) -> Plant:
    """The scenario's plant at its initial state."""
    scenario = get_scenario(config.scenario)
    if scenario.plant == "scenario2":
        return Scenario2Plant(scenario.ego_initial)
    return LongitudinalVehicle(config.vehicle, scenario.ego_initial)


def _measure(noise: SnrNoise, prefix: str, position: float, speed: float, accel: float) -> Measurement:
    """A noisy measurement of one vehicle (accel NaN when the vehicle does not measure it)."""
    return Measurement(
        noise.apply(prefix + "x", position),
        noise.apply(prefix + "v", speed),
        noise.apply(prefix + "a", accel) if math.isfinite(accel) else math.nan,
    )


def simulate(
    config: RunConfig, lead: LeadTrajectory | None = None, controller: Controller | None = None
) -> RunRecord:
    """Run the closed loop for config.duration; `lead` defaults to the scenario's trajectory."""
    lead = lead if lead is not None else get_scenario(config.scenario).make_lead()
    plant = make_plant(config)
    controller = controller or make_controller(config.controller, config.actuator.u_max)
    ego_filter, lead_filter = KinematicFilter(config.estimator.ego), KinematicFilter(config.estimator.lead)
    noise = SnrNoise(None if math.isinf(config.noise.snr_db) else config.noise.snr_db, config.seed)
    spacing, dt, u_max = config.spacing, config.control_period, config.actuator.u_max
    disturbance = config.disturbance
    steps = int(round(config.duration / dt))
    rows = np.empty((steps, len(COLUMNS)))
    measures_accel = plant.order >= 3
    start = time.perf_counter()
    for i in range(steps):
        t = i * dt
        x = plant.state
        lx, lv, la = lead.state(t)
        ego_true = Kinematics(x[0], x[1], x[2] if measures_accel else 0.0)
        ego = ego_filter.update(
            _measure(noise, "ego_", x[0], x[1], x[2] if measures_accel else math.nan), dt
        )
        lead_est = lead_filter.update(_measure(noise, "lead_", lx, lv, math.nan), dt)
        errors = spacing.errors(lead_est, ego)
        out = controller.step(errors, dt)
        u_applied = out.throttle * u_max
        jerk = plant.highest_derivative(u_applied, disturbance(t)) if measures_accel else 0.0
        e_true = spacing.errors(Kinematics(lx, lv, la), ego_true)[0]
        rows[i] = (
            t, lx, lv, la, x[0], x[1], ego_true.accel, jerk, lx - x[0], e_true, *errors, out.s,
            out.u, out.u_c, out.u_n, out.throttle,
            _or_nan(out.k), _or_nan(out.alpha), _or_nan(out.q), float(out.saturated),
        )
        plant.advance(u_applied, t, dt, disturbance, config.plant_substeps)
    wall = time.perf_counter() - start
    return RunRecord(config, {name: rows[:, j] for j, name in enumerate(COLUMNS)}, wall)


def _or_nan(value: float | None) -> float:
    return math.nan if value is None else value
