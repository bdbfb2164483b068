"""Controller settings for a vehicle following with a time headway, on ideal measurements
(HEADWAY_*: the offline simulator's and the ideal SITL's) and against an autopilot's noisy
estimate (NOISY_SENSORS_*: the service's defaults, and the demo's default profile).

With h > 0 the spacing error e = gap - d0 - h v has relative degree 2 in the throttle
(speed is two integrations from it; the speed error of cruise too), so the surface is
first order, s = e' + lambda e (n = 2): with the paper's n = 3, s would carry -h * jerk,
which the throttle moves within one step, and the loop chatters. The larger k(0) and
alpha(0) give the braking authority a hard-stopping lead needs; the paper's k(0) = 1,
alpha(0) = 3 suit its gentle Scenario 1 only.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from smlc_rover.core.baselines import SMCConfig
from smlc_rover.core.controller import ControllerConfig
from smlc_rover.core.estimator import EstimatorConfig
from smlc_rover.core.smlc import SMLCConfig

HEADWAY_SMLC: dict[str, Any] = {"order": 2, "k0": 5.0, "alpha0": 10.0}
HEADWAY_SMC: dict[str, Any] = {"order": 2, "k0": 5.0}


def headway_controller() -> ControllerConfig:
    """ControllerConfig with the headway settings for smlc and smc."""
    return ControllerConfig(smlc=SMLCConfig(**HEADWAY_SMLC), smc=SMCConfig(**HEADWAY_SMC))


NOISY_SENSORS_SMLC: dict[str, Any] = {"chi": 0.3, "sigma_min": 0.1, "sigma_ratio_max": 1.0}
"""SMLC settings for a vehicle whose state comes from an autopilot's estimate (docs/controller.md,
"Against sensor noise"): a boundary layer about 4 sigma of the noise of s wide, and widths
that neither collapse below the inputs' noise nor in one Euler step (eqs. 17-20)."""
NOISY_SENSORS_HEADWAY_SMLC: dict[str, Any] = {**NOISY_SENSORS_SMLC, "k0": 1.0}
"""The same for the headway follower, with the paper's k(0) = 1: k sgn(s) ~ k s / chi passes
k / chi times the noise of s into the force, so the larger k(0) of HEADWAY_SMLC chatters."""
NOISY_SENSORS_ESTIMATOR: dict[str, dict[str, Any]] = {
    "ego": {"process_psd": 10.0, "speed_std": 0.05, "accel_std": 0.1, "speed_bias_psd": 1e-5}
}
"""The ego filter against an autopilot's estimate (measured under ArduPilot: its speed reads
0.022 m/s low, an offset that wanders over seconds, and its accelerometer is noisy, so both
are trusted less and the speed's offset is learned from the position)."""


def noisy_sensors_controller(follow: bool = True) -> ControllerConfig:
    """The headway settings with those against an autopilot's noise: the follow regime's
    (`follow`) or the cruise regime's (without the follow regime's k(0))."""
    noisy = NOISY_SENSORS_HEADWAY_SMLC if follow else NOISY_SENSORS_SMLC
    return ControllerConfig(smlc=SMLCConfig(**{**HEADWAY_SMLC, **noisy}), smc=SMCConfig(**HEADWAY_SMC))


def noisy_sensors_estimator() -> EstimatorConfig:
    """EstimatorConfig with the ego filter against an autopilot's estimate."""
    ideal = EstimatorConfig()
    return replace(ideal, ego=replace(ideal.ego, **NOISY_SENSORS_ESTIMATOR["ego"]))
