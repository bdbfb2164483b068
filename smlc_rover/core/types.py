"""Plain data passed between the pure core's pieces: measurements, kinematics, errors, outputs,
and the settings that bound them (the actuator's full scale, the vehicle state's limits)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

from smlc_rover.settings import require_in

NAN = math.nan


@dataclass(frozen=True)
class ActuatorConfig:
    """Full-scale command u_max [plant units, N for the vehicle]: throttle = u / u_max in [-1, 1]."""

    u_max: float = 18.0

    def __post_init__(self) -> None:
        require_in(self.u_max, "u_max", 1e-3, 1e6, "N")


@dataclass(frozen=True)
class StateLimits:
    """What a vehicle's state may plausibly be: |speed| [m/s], |accel| [m/s^2], |position| from
    the origin [m], and the rate of turn of its heading [deg/s].

    A sample beyond them is invalid and an estimate beyond them fails safe: they bound the
    vehicle, not the link that reports it. Set max_speed to the vehicle's real top speed.
    """

    max_speed: float = 50.0
    max_accel: float = 100.0
    max_position: float = 1.0e5
    max_yaw_rate_deg: float = 360.0

    def __post_init__(self) -> None:
        require_in(self.max_speed, "max_speed", 0.01, 1000.0, "m/s")
        require_in(self.max_accel, "max_accel", 0.01, 1000.0, "m/s^2")
        require_in(self.max_position, "max_position", 1.0, 1.0e7, "m")
        require_in(self.max_yaw_rate_deg, "max_yaw_rate_deg", 1.0, 3600.0, "deg/s")


class Measurement(NamedTuple):
    """One sensor sample of a vehicle along its track; NaN marks a quantity not measured.

    Measurement, Kinematics and ControlOutput are named tuples: immutable like a frozen
    dataclass, and built several times faster (a control step makes several of each).
    """

    position: float = NAN
    speed: float = NAN
    accel: float = NAN


class Kinematics(NamedTuple):
    """Estimated longitudinal state of a vehicle: position [m], speed [m/s], accel, jerk."""

    position: float
    speed: float
    accel: float
    jerk: float = 0.0


class ControlOutput(NamedTuple):
    """What a controller computed in one step.

    u is the unsaturated command in plant units, throttle the saturated command in
    [-1, 1] (throttle * u_max is what the actuator applies). k, alpha and q are None
    for controllers that do not have them.
    """

    s: float
    u: float
    u_c: float
    u_n: float
    throttle: float
    saturated: bool
    k: float | None = None
    alpha: float | None = None
    q: float | None = None


class Evaluation(NamedTuple):
    """A controller's command on one input from its current state, nothing learned yet.

    `Controller.learn` adapts from it, without computing the command again; `detail` is
    whatever else the controller needs for that (SMLC: the firing of its network).
    """

    derivatives: Sequence[float]
    dt: float
    output: ControlOutput
    detail: Any = None


def saturate(u: float, u_max: float) -> tuple[float, bool]:
    """Throttle in [-1, 1] for command u with full scale u_max, and whether it clipped."""
    throttle = u / u_max
    if throttle > 1.0:
        return 1.0, True
    if throttle < -1.0:
        return -1.0, True
    return throttle, False
