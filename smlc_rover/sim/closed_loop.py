"""Offline closed loop: plant and lead from `sitl`, the core's estimator, spacing policy and
controller, stepped at the control period in-process. The same pieces run in the service.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from smlc_rover.core.controller import Controller, make_controller
from smlc_rover.core.estimator import KinematicFilter
from smlc_rover.core.types import ControlOutput, Measurement
from smlc_rover.sim.config import RunConfig
from smlc_rover.world.noise import SnrNoise
from smlc_rover.world.plant import LongitudinalVehicle, Plant, Scenario2Plant
from smlc_rover.world.scenarios import Scenario, get_scenario

COLUMNS = (
    "t",
    "lead_x",
    "lead_v",
    "lead_a",
    "ego_x",
    "ego_v",
    "ego_a",
    "gap",
    "e_true",
    "e",
    "e_dot",
    "e_ddot",
    "s",
    "u",
    "u_c",
    "u_n",
    "throttle",
    "k",
    "alpha",
    "q",
    "saturated",
)
RECORDED = (*COLUMNS[: COLUMNS.index("s")], *ControlOutput._fields)
"""The order of a step's row in `simulate`: the truth and the errors, then ControlOutput's
fields as they are (named as the columns, but `saturated` before k, alpha and q)."""


@dataclass
class RunRecord:
    """Every step of a run as columns (COLUMNS plus ego_jerk), and the wall time it took."""

    config: RunConfig
    columns: dict[str, np.ndarray]
    wall_s: float


def make_plant(config: RunConfig, scenario: Scenario) -> Plant:
    """The scenario's plant at its initial state."""
    if scenario.plant == "scenario2":
        return Scenario2Plant(scenario.ego_initial)
    return LongitudinalVehicle(config.vehicle, scenario.ego_initial)


def _measure(
    noise: SnrNoise, channels: tuple[str, str, str], position: float, speed: float, accel: float
) -> Measurement:
    """A noisy measurement of one vehicle on its noise `channels` (accel NaN when the vehicle
    does not measure it)."""
    if noise.snr_db is None:  # no noise: apply would return every value unchanged
        return Measurement(position, speed, accel)
    x, v, a = channels
    return Measurement(
        noise.apply(x, position),
        noise.apply(v, speed),
        noise.apply(a, accel) if math.isfinite(accel) else math.nan,
    )


def simulate(
    config: RunConfig, scenario: Scenario | None = None, controller: Controller | None = None
) -> RunRecord:
    """Run the closed loop for config.duration.

    `scenario` defaults to the named one of the config (a CSV scenario must be passed);
    `controller` to a fresh one of the configured kind.
    """
    scenario = scenario or get_scenario(config.scenario)
    lead = scenario.make_lead()
    plant = make_plant(config, scenario)
    controller = controller or make_controller(config.controller, config.actuator.u_max)
    ego_filter, lead_filter = KinematicFilter(config.estimator.ego), KinematicFilter(config.estimator.lead)
    noise = SnrNoise(None if math.isinf(config.noise.snr_db) else config.noise.snr_db, config.seed)
    spacing, dt = config.spacing, config.control_period
    u_max = config.vehicle.u_max  # the plant's own force; the controller models it as actuator.u_max
    disturbance, substeps = config.disturbance, config.vehicle.substeps
    steps = int(round(config.duration / dt))
    rows = []
    measures_accel = plant.order >= 3
    ego_channels, lead_channels = ("ego_x", "ego_v", "ego_a"), ("lead_x", "lead_v", "lead_a")
    start = time.perf_counter()
    for i in range(steps):
        t = i * dt
        x = plant.state
        ego_x, ego_v = x[0], x[1]
        ego_a = x[2] if measures_accel else math.nan
        lx, lv, la = lead.state(t)
        ego = ego_filter.update(_measure(noise, ego_channels, ego_x, ego_v, ego_a), dt)
        lead_est = lead_filter.update(_measure(noise, lead_channels, lx, lv, math.nan), dt)
        errors = spacing.errors(lead_est, ego)
        out = controller.step(errors, dt)
        gap, recorded_a = lx - ego_x, ego_a if measures_accel else 0.0
        # One row a step, concatenated in C: the truth, then the errors and the output as the
        # tuples they are (RECORDED's order; NumPy converts None to NaN and bools to 0 and 1).
        rows.append((t, lx, lv, la, ego_x, ego_v, recorded_a, gap, spacing.error(gap, ego_v)) + errors + out)
        plant.advance(out.throttle * u_max, t, dt, disturbance, substeps)
    table = np.array(rows, dtype=float).reshape(steps, len(RECORDED))
    columns = {name: table[:, RECORDED.index(name)] for name in COLUMNS}
    # Jerk as the ZOH plant's mean rate of acceleration over each control period.
    columns["ego_jerk"] = np.gradient(columns["ego_a"], dt) if steps > 1 else np.zeros(steps)
    return RunRecord(config, columns, time.perf_counter() - start)
