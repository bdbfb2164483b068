"""Kinematic state estimation: position, speed, acceleration (and jerk) from noisy samples.

The paper assumes e, e' and e'' are available; a vehicle measures position, speed
and perhaps acceleration, never jerk, and the lead's acceleration only indirectly.
Each vehicle gets a steady-state Kalman filter on a chain of integrators driven by
white noise on its highest derivative. Gains are computed once per (dt, set of
measured channels) and cached, so a step is a few small matrix products.

An autopilot's speed can disagree with its own position (ArduPilot Rover SITL's vx
reads 0.022 m/s low, at rest too, while its position advances at the true rate): with
`speed_bias_psd > 0` the filter also estimates that offset, as a random walk the
speed channel sees and the position channel does not, so the speed it reports follows
the position's slope.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import compress, product
from operator import mul

import numpy as np

from smlc_rover.core.types import Kinematics, Measurement
from smlc_rover.settings import require, require_in

_CHANNELS = ("position", "speed", "accel")
_INDICES = range(len(_CHANNELS))
_MEASURED = {
    finite: tuple(compress(_INDICES, finite)) for finite in product((False, True), repeat=len(_CHANNELS))
}
"""The indices of the measured channels for each pattern of finite ones: looked up per sample,
not built."""
MODEL_CACHE_SIZE = 64


@dataclass(frozen=True)
class FilterConfig:
    """Noise model of one vehicle's filter.

    order: 3 estimates (x, v, a), 4 also the jerk. process_psd: spectral density of the
    white noise on the highest derivative (how fast it may change). *_std: measurement
    noise standard deviations. speed_bias_psd: spectral density [(m/s)^2/s] of the random
    walk of an offset in the speed channel, estimated beside the kinematics; 0 (the
    default) means the speed is unbiased and the filter has no such state.
    """

    order: int = 4
    process_psd: float = 100.0
    position_std: float = 0.01
    speed_std: float = 0.01
    accel_std: float = 0.02
    speed_bias_psd: float = 0.0

    def __post_init__(self) -> None:
        require(self.order in (3, 4), "order", "must be 3 (x, v, a) or 4 (x, v, a, jerk)")
        require_in(self.process_psd, "process_psd", 1e-9, 1e9)
        for name in ("position_std", "speed_std", "accel_std"):
            require_in(getattr(self, name), name, 1e-9, 1e6)
        require_in(self.speed_bias_psd, "speed_bias_psd", 0.0, 1e6)

    @property
    def states(self) -> int:
        """Length of the state vector: the kinematics, and the speed offset when it is estimated."""
        return self.order + (self.speed_bias_psd > 0)


@dataclass(frozen=True)
class EstimatorConfig:
    """Filters for the ego vehicle (with jerk: e'' needs it when h > 0) and for the lead."""

    ego: FilterConfig = FilterConfig(order=4, process_psd=100.0)
    lead: FilterConfig = FilterConfig(order=3, process_psd=1.0)


def _transition(order: int, dt: float) -> np.ndarray:
    """Exact discrete transition of a chain of `order` integrators over dt."""
    a = np.eye(order)
    for i in range(order):
        for j in range(i + 1, order):
            a[i, j] = dt ** (j - i) / math.factorial(j - i)
    return a


def _process_noise(order: int, dt: float, psd: float) -> np.ndarray:
    """Discretised covariance of white noise of density psd on the last integrator."""
    q = np.empty((order, order))
    n = order - 1
    for i in range(order):
        for j in range(order):
            p = 2 * n - i - j + 1
            q[i, j] = psd * dt**p / (math.factorial(n - i) * math.factorial(n - j) * p)
    return q


def _model_matrices(
    cfg: FilterConfig, dt: float, measured: tuple[int, ...], std: np.ndarray, with_bias: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, Q, H, R) of the filter over dt with the `measured` channels: the integrator chain,
    and `with_bias`, the speed offset as a random walk that the speed channel adds to the speed."""
    order = cfg.order
    n = order + with_bias
    a, q = np.eye(n), np.zeros((n, n))
    a[:order, :order] = _transition(order, dt)
    q[:order, :order] = _process_noise(order, dt, cfg.process_psd)
    h = np.zeros((len(measured), n))
    h[np.arange(len(measured)), list(measured)] = 1.0
    if with_bias:
        q[order, order] = cfg.speed_bias_psd * dt
        h[[i for i, channel in enumerate(measured) if channel == 1], order] = 1.0
    return a, q, h, np.diag(std[list(measured)] ** 2)


def steady_state_gain(
    a: np.ndarray, q: np.ndarray, h: np.ndarray, r: np.ndarray, iterations: int = 60
) -> np.ndarray:
    """The Kalman gain the filter converges to: K = P H' (H P H' + R)^-1 with P the
    stabilising solution of the filter Riccati equation
    P = A P A' - A P H' (H P H' + R)^-1 H P A' + Q, found by the structure-preserving
    doubling algorithm (quadratic convergence: a few dozen iterations at most).
    """
    n = a.shape[0]
    identity = np.eye(n)
    a_k, g_k, p_k = a.T.copy(), h.T @ np.linalg.solve(r, h), q.copy()
    for _ in range(iterations):
        w = np.linalg.inv(identity + g_k @ p_k)
        a_next = a_k @ w @ a_k
        g_k = g_k + a_k @ w @ g_k @ a_k.T
        p_next = p_k + a_k.T @ p_k @ w @ a_k
        converged = np.max(np.abs(p_next - p_k)) <= 1e-13 * np.max(np.abs(p_next))
        a_k, p_k = a_next, p_next
        if converged:
            break
    return p_k @ h.T @ np.linalg.inv(h @ p_k @ h.T + r)


Rows = tuple[tuple[float, ...], ...]
"""A filter's update x+ = M x + K z as rows [M_r | K_r], applied to the list x + z."""


class KinematicFilter:
    """Steady-state Kalman filter of one vehicle's longitudinal kinematics.

    The gains are computed with numpy, once per model; the update (a 4x7 product at most)
    runs on plain floats. In the service's loop, which runs with cold caches after each
    sleep, that costs about 20 us a step less than numpy's calls, and the update does not
    depend on the BLAS kernel chosen for the CPU (some fuse multiply-adds, which round
    differently).
    """

    def __init__(self, config: FilterConfig) -> None:
        self.config = config
        n = self._order = config.order
        self._n_meas = min(n, len(_CHANNELS))
        self._has_bias = config.states > n  # a speed-offset state after the kinematics
        self._std = np.array([config.position_std, config.speed_std, config.accel_std])
        self._x: list[float] | None = None
        self._cache: dict[tuple[int, tuple[int, ...], bool], Rows] = {}

    @property
    def initialised(self) -> bool:
        """Whether a first measurement has been taken."""
        return self._x is not None

    def reset(self) -> None:
        """Forget the state; the next measurement re-initialises it."""
        self._x = None

    def _model(self, dt: float, measured: tuple[int, ...], with_bias: bool) -> Rows:
        """The rows [M_r | K_r] of x+ = M x + K z, M = (I - K H) A, for this dt and set of
        measured channels.

        Computed once per (dt to 0.1 ms, channels) and cached; the cache keeps the
        MODEL_CACHE_SIZE most recent, so a jittery clock cannot grow it without bound.
        """
        key = (round(dt * 1e4), measured, with_bias)
        rows = self._cache.get(key)
        if rows is None:
            if len(self._cache) >= MODEL_CACHE_SIZE:
                del self._cache[next(iter(self._cache))]
            a, q, h, r = _model_matrices(self.config, dt, measured, self._std, with_bias)
            gain = steady_state_gain(a, q, h, r)
            propagate = (np.eye(len(a)) - gain @ h) @ a
            rows = self._cache[key] = tuple(map(tuple, np.hstack([propagate, gain]).tolist()))
        return rows

    def update(self, measurement: Measurement, dt: float) -> Kinematics:
        """Predict over dt, correct with the finite channels of `measurement`, return the estimate."""
        z_all = measurement[: self._n_meas]  # (position, speed, accel): Measurement's order
        measured = _MEASURED[tuple(map(math.isfinite, z_all))]
        x = self._x
        if x is None:
            if not measured:
                raise ValueError("the first measurement of a filter needs at least one channel")
            x = self._x = [0.0] * self.config.states
            for i in measured:
                x[i] = float(z_all[i])
            return self.estimate()
        if not dt > 0:
            raise ValueError(f"estimator dt must be > 0, got {dt}")
        order = self._order
        if not measured:
            x[:order] = _product(_transition(order, dt).tolist(), x[:order])
            return self.estimate()
        # Every channel measured, z is the measurement itself (and the offset, if there is
        # one, is learned: no correction below).
        z = list(z_all) if len(measured) == len(z_all) else [z_all[i] for i in measured]
        # The offset is learned from a position and a speed together: the speed alone cannot
        # tell an offset from a speed (and a position alone says nothing of the offset).
        # Otherwise the speed is corrected by the offset learned so far.
        learns_bias = self._has_bias and 0 in measured and 1 in measured
        if self._has_bias and not learns_bias and 1 in measured:
            z = [v - x[order] if channel == 1 else v for channel, v in zip(measured, z)]
        rows = self._model(dt, measured, learns_bias)
        # x+ = M x + K z, on every state or, the offset held, on the kinematics only
        kept = len(rows)
        x[:kept] = _product(rows, x[:kept] + z)
        return self.estimate()

    def estimate(self) -> Kinematics:
        """The current estimate (jerk 0 for an order-3 filter; without the speed offset)."""
        x = self._x
        if x is None:
            raise ValueError("the filter has no measurement yet")
        return Kinematics(*x[: self._order])

    @property
    def speed_bias(self) -> float:
        """The estimated offset of the speed channel [m/s] (0 when it is not estimated)."""
        if self._x is None or not self._has_bias:
            return 0.0
        return self._x[self.config.order]


def _product(rows: Sequence[Sequence[float]], v: list[float]) -> list[float]:
    """The matrix `rows` times the vector v, row by row, in plain floats (a loop: a
    comprehension costs a tenth more at this size)."""
    out = []
    for row in rows:
        out.append(sum(map(mul, row, v)))
    return out
