"""Plants of the paper, integrated with RK4 under a zero-order hold on the input.

`LongitudinalVehicle` is Scenario 1 (adaptive cruise control); `Scenario2Plant`
is the numerical system of Scenario 2. Both are pure: the caller supplies time,
the input and the disturbance.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from smlc_rover.settings import require, require_in

State = tuple[float, ...]
Derivative = Callable[[Sequence[float], float, float], State]


@dataclass(frozen=True)
class VehicleParams:
    """Scenario 1 parameters: mass m [kg], aerodynamic drag k_a [kg/m], engine lag tau [s], the
    drive's full-scale force u_max [N] (plant input u = throttle * u_max), and the RK4 steps
    per control period it is integrated in (`Plant.advance`).

    u_max is the plant's own force; a controller's model of it is its `actuator.u_max`.
    """

    mass: float = 9.0
    drag: float = 0.26
    tau: float = 0.1
    u_max: float = 18.0
    substeps: int = 2

    def __post_init__(self) -> None:
        require(self.mass > 0, "mass", "must be > 0 kg")
        require(self.drag >= 0, "drag", "must be >= 0")
        require(self.tau > 0, "tau", "must be > 0 s")


def rk4_step(f: Derivative, x: State, u: float, d: float, h: float) -> State:
    """One classical Runge-Kutta step of x' = f(x, u, d), u and d held over the step."""
    half = 0.5 * h
    k1 = f(x, u, d)
    k2 = f([xi + half * ki for xi, ki in zip(x, k1)], u, d)
    k3 = f([xi + half * ki for xi, ki in zip(x, k2)], u, d)
    k4 = f([xi + h * ki for xi, ki in zip(x, k3)], u, d)
    sixth = h / 6.0
    return tuple([xi + sixth * (a + 2.0 * (b + c) + e) for xi, a, b, c, e in zip(x, k1, k2, k3, k4)])


def rk4_step_3(f: Derivative, x: State, u: float, d: float, h: float) -> State:
    """`rk4_step` for a three-state plant, written out component by component: the same
    operations in the same order (bit-identical, a test compares them), at a third of the
    cost of the comprehensions at this size (the vehicle's, in the simulator and the SITL)."""
    half = 0.5 * h
    x0, x1, x2 = x
    a0, a1, a2 = f(x, u, d)
    b0, b1, b2 = f((x0 + half * a0, x1 + half * a1, x2 + half * a2), u, d)
    c0, c1, c2 = f((x0 + half * b0, x1 + half * b1, x2 + half * b2), u, d)
    e0, e1, e2 = f((x0 + h * c0, x1 + h * c1, x2 + h * c2), u, d)
    sixth = h / 6.0
    return (
        x0 + sixth * (a0 + 2.0 * (b0 + c0) + e0),
        x1 + sixth * (a1 + 2.0 * (b1 + c1) + e1),
        x2 + sixth * (a2 + 2.0 * (b2 + c2) + e2),
    )


class Plant:
    """A chain-of-integrators plant x1' = x2, ..., xn' = f(x) + g u + d, stepped with RK4."""

    order: int

    def __init__(self, initial: State) -> None:
        self.state: State = tuple(float(v) for v in initial)

    def derivative(self, x: Sequence[float], u: float, d: float) -> State:
        """x' for state x, input u and disturbance d."""
        raise NotImplementedError

    def advance(
        self, u: float, t: float, dt: float, disturbance: Callable[[float], float], substeps: int
    ) -> None:
        """Advance by dt with u held (zero-order hold) in `substeps` RK4 steps.

        The disturbance is sampled at the midpoint of each substep.
        """
        h = dt / substeps
        x = self.state
        step = rk4_step_3 if len(x) == 3 else rk4_step
        for i in range(substeps):
            x = step(self.derivative, x, u, disturbance(t + (i + 0.5) * h), h)
        self.state = x


class LongitudinalVehicle(Plant):
    """Paper Scenario 1: position, speed, acceleration of a vehicle with engine lag and drag.

    x3' = -2 (k_a/m) |x2| x3 - (1/tau)(x3 + (k_a/m) x2 |x2|) + u/(m tau) + d.
    This is the paper's model with x2^2 written x2 |x2| so that drag opposes motion
    in reverse too; for x2 >= 0 it is the paper's equation exactly.
    """

    order = 3

    def __init__(self, params: VehicleParams, initial: State = (0.0, 0.0, 0.0)) -> None:
        super().__init__(initial)
        self.params = params

    @property
    def params(self) -> VehicleParams:
        """The vehicle's parameters (settable: the SITL changes them at run time)."""
        return self._params

    @params.setter
    def params(self, params: VehicleParams) -> None:
        self._params = params
        # The model's constants, computed once per parameter set (the values the equation
        # would compute inline on every evaluation).
        self._ka_m = params.drag / params.mass
        self._minus_2ka_m = -2.0 * self._ka_m  # the equation's -2 (k_a/m), evaluated first there too
        self._tau = params.tau
        self._m_tau = params.mass * params.tau

    def derivative(self, x: Sequence[float], u: float, d: float) -> State:
        _, v, a = x
        ka_m, speed = self._ka_m, abs(v)
        jerk = self._minus_2ka_m * speed * a - (a + ka_m * v * speed) / self._tau + u / self._m_tau + d
        return (v, a, jerk)


class Scenario2Plant(Plant):
    """Paper Scenario 2: x1' = x2, x2' = -2 x1 - x2 + exp(x1) + u + d."""

    order = 2

    def __init__(self, initial: State = (1.0, -1.0)) -> None:
        super().__init__(initial)

    def derivative(self, x: Sequence[float], u: float, d: float) -> State:
        x1, x2 = x
        # exp is capped so that a diverging baseline controller cannot overflow the plant.
        return (x2, -2.0 * x1 - x2 + math.exp(min(x1, 50.0)) + u + d)


def require_plant(plant: VehicleParams, prefix: str = "") -> None:
    """The plant's physical ranges (the SITL's vehicle and `simulate`'s alike)."""
    require_in(plant.mass, f"{prefix}mass", 0.1, 10_000.0, "kg")
    require_in(plant.drag, f"{prefix}drag", 0.0, 100.0, "kg/m")
    require_in(plant.tau, f"{prefix}tau", 0.001, 10.0, "s")
    require_in(plant.u_max, f"{prefix}u_max", 0.01, 10_000.0, "N")
    require_in(plant.substeps, f"{prefix}substeps", 1, 100)
