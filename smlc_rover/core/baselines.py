"""Baseline controllers behind the same interface as SMLC: a PID and the conventional SMC term."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from smlc_rover.core.surface import sliding_surface, smooth_sign, surface_coefficients
from smlc_rover.core.types import ControlOutput, Evaluation, saturate
from smlc_rover.settings import GAIN_MAX, require, require_in


class Baseline:
    """What the baselines share: `evaluate`, `evaluate_tracking` and `learn` (the Controller
    interface AdaptiveCruise uses) as steps on the evaluation's input. A baseline's step costs
    little, so its learning step need not reuse the evaluation's work."""

    def step(self, derivatives: Sequence[float], dt: float, learn: bool = True) -> ControlOutput:
        """One control period; learn=False adapts nothing."""
        raise NotImplementedError

    def shift_output(self, delta: float) -> None:
        """Bumpless transfer: move the state so that u changes by delta."""
        raise NotImplementedError

    def evaluate(self, derivatives: Sequence[float], dt: float) -> Evaluation:
        """The command on `derivatives` from the current state, nothing learned."""
        return Evaluation(derivatives, dt, self.step(derivatives, dt, learn=False))

    def evaluate_tracking(self, derivatives: Sequence[float], dt: float, u: float) -> Evaluation:
        """Shift the output so that u_n on `derivatives` equals u, then evaluate."""
        self.shift_output(u - self.step(derivatives, dt, learn=False).u_n)
        return self.evaluate(derivatives, dt)

    def learn(self, evaluation: Evaluation) -> ControlOutput:
        """The learning step on the evaluation's input (the state must not have changed since)."""
        return self.step(evaluation.derivatives, evaluation.dt)


@dataclass(frozen=True)
class PIDConfig:
    """PID on the error e with derivative e' (no derivative kick: e' comes from the estimator).

    Gains are tuned by `smlc-rover tune-pid` on the nominal paper-acc run (README).
    """

    kp: float = 285.714
    ki: float = 1.0
    kd: float = 100.0

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd"):
            require_in(getattr(self, name), name, 0.0, GAIN_MAX)


class PID(Baseline):
    """u = kp e + ki int(e) + kd e', with conditional integration while saturated."""

    def __init__(self, config: PIDConfig, u_max: float) -> None:
        self.config = config
        self.u_max = u_max
        self.integral = 0.0

    def step(self, derivatives: Sequence[float], dt: float, learn: bool = True) -> ControlOutput:
        """One control period on (e, e', ...); learn=False leaves the integral alone."""
        e, de = derivatives[0], derivatives[1]
        if not (math.isfinite(e) and math.isfinite(de)):
            raise ValueError(f"PID needs finite e and e', got {e}, {de}")
        c = self.config
        instantaneous, integral = c.kp * e + c.kd * de, c.ki * self.integral
        u = instantaneous + integral
        throttle, saturated = saturate(u, self.u_max)
        if learn and not (saturated and u * e > 0):
            self.integral += e * dt
        # Reported like SMLC: the memoryless part as u_c, the integrated part as u_n.
        return ControlOutput(e, u, instantaneous, integral, throttle, saturated)

    def shift_output(self, delta: float) -> None:
        """Bumpless transfer: move the integral so that u changes by delta."""
        if self.config.ki > 0:
            self.integral += delta / self.config.ki

    def state_dict(self) -> dict[str, Any]:
        """The learned (integrated) state as plain data."""
        return {"integral": self.integral}

    def load_state_dict(self, data: dict[str, Any]) -> None:
        """Resume from `state_dict` output (ValueError if it is malformed)."""
        integral = _finite_field(data, "integral")
        if abs(integral) > GAIN_MAX:
            raise ValueError(f"PID state: integral {integral:g} is beyond +-{GAIN_MAX:g}")
        self.integral = integral


@dataclass(frozen=True)
class SMCConfig:
    """The conventional term alone: u = k sgn(s) with k' = gamma_k |s| / 2 (eqs. 2-3, 12, 41)."""

    order: int = 3
    lam: float = 1.0
    gamma_k: float = 0.1
    k0: float = 1.0
    chi: float = 0.05
    dead_zone: float = 0.001
    k_max: float = 20.0

    def __post_init__(self) -> None:
        for name in ("lam", "gamma_k", "k0", "chi", "dead_zone", "k_max"):
            require_in(getattr(self, name), name, 1e-9, GAIN_MAX)
        require(self.k_max >= self.k0, "k_max", "must be >= k0")


class SMC(Baseline):
    """Adaptive-gain sliding mode control without learning: the SMLC minus the T2NFC."""

    def __init__(self, config: SMCConfig, u_max: float) -> None:
        self.config = config
        self.u_max = u_max
        self.k = config.k0
        self._coefficients = surface_coefficients(config.order, config.lam)

    def step(self, derivatives: Sequence[float], dt: float, learn: bool = True) -> ControlOutput:
        """One control period on (e, e', e'', ...); learn=False leaves k alone."""
        if not all(map(math.isfinite, derivatives)):
            raise ValueError(f"SMC needs finite error derivatives, got {derivatives}")
        c = self.config
        s = sliding_surface(derivatives, self._coefficients)
        u = self.k * smooth_sign(s, c.chi)
        throttle, saturated = saturate(u, self.u_max)
        if learn and abs(s) >= c.dead_zone and not saturated:
            self.k = min(c.k_max, self.k + dt * c.gamma_k * abs(s) / 2.0)
        return ControlOutput(s, u, u, 0.0, throttle, saturated, k=self.k)

    def shift_output(self, delta: float) -> None:
        """SMC has no state to shift: its output is k sgn(s) alone."""

    def state_dict(self) -> dict[str, Any]:
        """The adapted gain as plain data."""
        return {"k": self.k}

    def load_state_dict(self, data: dict[str, Any]) -> None:
        """Resume from `state_dict` output (ValueError if it is malformed)."""
        k = _finite_field(data, "k")
        if not 0.0 <= k <= self.config.k_max:
            raise ValueError(f"SMC state: k = {k:g} not in 0..k_max {self.config.k_max:g}")
        self.k = k


def _finite_field(data: dict[str, Any], key: str) -> float:
    """data[key] as a finite float, or a ValueError naming the key."""
    try:
        value = float(data[key])
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"controller state: missing or malformed {key!r} ({exc})") from exc
    if not math.isfinite(value):
        raise ValueError(f"controller state: {key!r} is not finite")
    return value
