"""Configuration of an offline closed-loop run, with per-scenario paper defaults and overrides."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

from smlc_rover.core.controller import ControllerConfig
from smlc_rover.core.estimator import EstimatorConfig
from smlc_rover.core.presets import HEADWAY_SMC, HEADWAY_SMLC
from smlc_rover.core.spacing import SpacingPolicy
from smlc_rover.core.types import ActuatorConfig
from smlc_rover.settings import require, require_in, updated
from smlc_rover.world.disturbance import Disturbance
from smlc_rover.world.plant import VehicleParams, require_plant
from smlc_rover.world.scenarios import Scenario, get_scenario


@dataclass(frozen=True)
class NoiseConfig:
    """Sensor noise as SNR in dB (the paper's measure); inf means no noise."""

    INFINITE_ALLOWED: ClassVar[frozenset[str]] = frozenset({"snr_db"})
    snr_db: float = math.inf


@dataclass(frozen=True)
class RunConfig:
    """Everything that defines one offline run; every field is reachable with --set.

    `vehicle` is the plant, under the SITL's keys (paper-noise's plant uses only its u_max
    and substeps); `actuator.u_max` is the controller's model of the plant's force.
    """

    MOVED: ClassVar[dict[str, str]] = {"plant_substeps": "vehicle.substeps"}
    scenario: str = "paper-acc"
    duration: float = 60.0
    seed: int = 0
    control_period: float = 0.01
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    actuator: ActuatorConfig = field(default_factory=ActuatorConfig)
    disturbance: Disturbance = field(default_factory=Disturbance)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    spacing: SpacingPolicy = field(default_factory=SpacingPolicy)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)

    def __post_init__(self) -> None:
        require(self.scenario != "", "scenario", "must name the scenario")
        require_in(self.duration, "duration", 0.01, 86_400.0, "s")
        require_in(self.control_period, "control_period", 1e-4, 1.0, "s")
        require_plant(self.vehicle, "vehicle.")


_SCENARIO2_LAW = {"order": 2, "lam": 2.0, "gamma_k": 1.0}


def scenario_defaults(scenario: Scenario) -> dict[str, Any]:
    """The paper's settings for a scenario, as overrides of the embedded defaults."""
    preset: dict[str, Any] = {
        "scenario": scenario.name,
        "duration": scenario.duration,
        "spacing": {"headway": scenario.headway, "standstill": scenario.standstill},
        "noise": {"snr_db": scenario.snr_db if scenario.snr_db is not None else math.inf},
    }
    if not scenario.disturbance:
        preset["disturbance"] = {"offset": 0.0, "amplitude": 0.0}
    if not scenario.paper:
        # h > 0: the headway settings (core/presets.py explains why).
        preset["controller"] = {"smlc": dict(HEADWAY_SMLC), "smc": dict(HEADWAY_SMC)}
    if scenario.plant == "scenario2":
        # Paper Scenario 2: lambda = 2, gamma_k = 1, gamma_alpha = 0.1, alpha(0) = 0.03.
        preset["controller"] = {
            "smlc": {**_SCENARIO2_LAW, "gamma_alpha": 0.1, "alpha0": 0.03},
            "smc": dict(_SCENARIO2_LAW),
        }
        preset["estimator"] = {"ego": {"order": 3}}
    return preset


def build_run_config(scenario: Scenario | str, overrides: list[str]) -> RunConfig:
    """Embedded defaults, then the scenario's settings, then `key=value` overrides."""
    if isinstance(scenario, str):
        scenario = get_scenario(scenario)
    return updated(RunConfig(), scenario_defaults(scenario), overrides)
