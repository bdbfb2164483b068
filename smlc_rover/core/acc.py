"""Adaptive cruise control: a follow regime (spacing policy) and a cruise regime (set speed),
each with its own controller, the more cautious command winning, and no jump at a switch.

Pure: kinematics and dt in, a throttle out. The selection is the override-control
scheme of process control: the regime not in charge keeps its learned part u_n equal
to the command last applied, so its command differs from it only by its own u_c =
k sgn(s); the regime asking for less throttle wins, and a switch starts from the
command in force (bumpless). Only the regime in charge learns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

from smlc_rover.core.controller import Controller, ControllerConfig, make_controller
from smlc_rover.core.presets import headway_controller
from smlc_rover.core.spacing import SpacingPolicy, speed_errors
from smlc_rover.core.types import ControlOutput, Evaluation, Kinematics
from smlc_rover.settings import require, require_in

Regime = Literal["follow", "cruise"]
SPEED_MAX = 100.0
"""The largest speed [m/s] a rover's cruise settings accept."""


@dataclass(frozen=True)
class CruiseConfig:
    """Speed regime: the set speed, the hard cap on any target, and when a lead counts.

    cap_follow: cruise also competes while following (the more cautious command wins);
    false, cruise drives only when there is no lead in range (the paper's scenarios).
    max_speed caps reverse too: moving backwards at max_speed or more, no negative throttle
    is sent; allow_reverse false sends none once the rover is at a standstill or backing.
    """

    set_speed: float = 2.0
    max_speed: float = 3.0
    follow_range: float = 30.0
    cap_follow: bool = True
    allow_reverse: bool = True
    controller: ControllerConfig = field(default_factory=headway_controller)

    def __post_init__(self) -> None:
        require_in(self.set_speed, "set_speed", 0.0, SPEED_MAX, "m/s")
        require_in(self.max_speed, "max_speed", 0.0, SPEED_MAX, "m/s")
        require(self.max_speed >= self.set_speed, "max_speed", "must be >= set_speed")
        require_in(self.follow_range, "follow_range", 0.1, 10_000.0, "m")


class AccStep(NamedTuple):
    """One decision: the regime in charge, its errors and output, and the throttle to send
    (a named tuple, as ControlOutput: built every control period)."""

    regime: Regime
    errors: tuple[float, float, float]
    output: ControlOutput
    throttle: float


class AdaptiveCruise:
    """Follow and cruise regimes with min-selection, bumpless transfer and a throttle slew limit."""

    def __init__(
        self,
        follow: ControllerConfig,
        cruise: CruiseConfig,
        spacing: SpacingPolicy,
        u_max: float,
        slew_rate: float,
    ) -> None:
        require(slew_rate >= 0, "slew_rate", "must be >= 0 (0: no limit)")
        self.cruise_config = cruise
        self.spacing = spacing
        self.u_max = u_max
        self.slew_rate = slew_rate
        self.controllers: dict[Regime, Controller] = {
            "follow": make_controller(follow, u_max),
            "cruise": make_controller(cruise.controller, u_max),
        }
        self.regime: Regime = "cruise"
        self.throttle = 0.0

    def reset_command(self, throttle: float = 0.0) -> None:
        """Take `throttle` as the command in force (e.g. 0 after a stop or a failsafe)."""
        self.throttle = throttle

    def step(
        self, ego: Kinematics, lead: Kinematics | None, dt: float, speed_limit: float = math.inf
    ) -> AccStep:
        """Choose the regime, step its controller (learning), and slew-limit the throttle.

        `lead` None (or farther than follow_range) leaves cruise alone in charge; the cruise
        target is min(set_speed, max_speed, speed_limit).
        """
        cfg = self.cruise_config
        target = min(cfg.set_speed, cfg.max_speed, max(0.0, speed_limit))
        errors: dict[Regime, tuple[float, float, float]] = {}
        if lead is not None and lead.position - ego.position <= cfg.follow_range:
            errors["follow"] = self.spacing.errors(lead, ego)
        if cfg.cap_follow or not errors:
            errors["cruise"] = speed_errors(target, ego)
        applied_u = self.throttle * self.u_max
        candidates: dict[Regime, Evaluation] = {}
        for regime, errs in errors.items():
            controller = self.controllers[regime]
            if regime == self.regime:
                candidates[regime] = controller.evaluate(errs, dt)
            else:
                # Track the command in force: u_n of the idle regime follows the applied u.
                candidates[regime] = controller.evaluate_tracking(errs, dt, applied_u)
        regime = min(candidates, key=lambda r: (candidates[r].output.throttle, r != self.regime))
        self.regime = regime
        # The winner learns from its evaluation (its command is not computed again).
        output = self.controllers[regime].learn(candidates[regime])
        self.throttle = self._reverse_cap(self._slew(output.throttle, dt), ego.speed)
        return AccStep(regime, errors[regime], output, self.throttle)

    def _reverse_cap(self, throttle: float, speed: float) -> float:
        """No negative throttle (which drives backwards once stopped) beyond the reverse limit:
        max_speed backwards, or a standstill when reverse is not allowed."""
        cfg = self.cruise_config
        limit = -cfg.max_speed if cfg.allow_reverse else 0.0
        return max(throttle, 0.0) if speed <= limit else throttle

    def _slew(self, throttle: float, dt: float) -> float:
        """Limit the change of throttle to slew_rate per second (0: unlimited)."""
        if self.slew_rate == 0:
            return throttle
        step = self.slew_rate * dt
        return min(self.throttle + step, max(self.throttle - step, throttle))
