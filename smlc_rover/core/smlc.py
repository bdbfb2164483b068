"""Sliding Mode Learning Control: u = u_c + u_n (paper eq. 1), the conventional term with
adaptive gain (eqs. 2-3) plus the T2NFC trained online by the sliding-mode learning laws
(eqs. 13-23). Pure: error signals and dt in, control out; no clocks, sockets or globals.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from smlc_rover.core import t2nfc
from smlc_rover.core.surface import sliding_surface, smooth_sign, surface_coefficients
from smlc_rover.core.types import ControlOutput, Evaluation, saturate
from smlc_rover.settings import GAIN_MAX, require, require_in

Triple = tuple[float, float, float]


@dataclass(frozen=True)
class SMLCConfig:
    """SMLC parameters. Paper values are the defaults; the rest are our documented guards.

    Paper (Scenario 1): order n = 3, lam = 1, gamma_k = gamma_alpha = 0.1, k(0) = 1,
    alpha(0) = 3, q(0) = 0.5, chi = 0.05 (eq. 41), dead-zone 0.001, floor 0.001.
    Not in the paper (chosen here, see README "Controller parameters"): MF centres and
    widths, width bounds, the bound on |x - c| (eqs. 13-16 grow it exponentially while
    sgn(s) < 0), caps on k and alpha, initial consequents, anti-windup.

    Deviation: consequent_gain scales the consequent law (eq. 21; the paper's gain is 1).
    In exact arithmetic the laws keep the normalised firings constant and the q term adds
    alpha sgn(s) to u_n', so u_n' = 2 alpha sgn(s) (appendix). Discretised, the MFs
    collapse onto the input, lower and upper firings coincide, eq. 22 is floored and q sits
    at a bound, so u_n' = alpha sgn(s) only. A gain of 2 restores the paper's rate; 3 keeps
    u_c below 10 % of the control on paper-acc whether or not the q term survives the
    discretisation (it does in-process, not always through the SITL). 1.0 is the literal law.
    """

    order: int = 3
    lam: float = 1.0
    gamma_k: float = 0.1
    gamma_alpha: float = 0.1
    k0: float = 1.0
    alpha0: float = 3.0
    q0: float = 0.5
    chi: float = 0.05
    dead_zone: float = 0.001
    denominator_floor: float = 0.001
    consequent_gain: float = 3.0
    k_max: float = 20.0
    alpha_max: float = 20.0
    sigma_min: float = 1e-6
    sigma_max: float = 20.0
    centre_offset_max: float = 20.0
    sigma_ratio_max: float = GAIN_MAX
    e_centres: Triple = (-1.0, 0.0, 1.0)
    e_sigma_lower: float = 0.5
    e_sigma_upper: float = 1.0
    de_centres: Triple = (-1.0, 0.0, 1.0)
    de_sigma_lower: float = 0.5
    de_sigma_upper: float = 1.0
    f0: float = 0.0
    freeze_when_saturated: bool = True

    def __post_init__(self) -> None:
        require(self.order >= 2, "order", "the T2NFC needs e and e', so n >= 2")
        require_in(self.order, "order", 2, 10)
        for name in (
            "lam",
            "gamma_k",
            "gamma_alpha",
            "k0",
            "alpha0",
            "chi",
            "dead_zone",
            "denominator_floor",
            "sigma_min",
            "centre_offset_max",
            "consequent_gain",
            "k_max",
            "alpha_max",
            "sigma_max",
            "sigma_ratio_max",
        ):
            require_in(getattr(self, name), name, 1e-9, GAIN_MAX)
        require_in(self.f0, "f0", -GAIN_MAX, GAIN_MAX)
        require(0.0 <= self.q0 <= 1.0, "q0", "must be in [0, 1]")
        require(self.k_max >= self.k0, "k_max", "must be >= k0")
        require(self.alpha_max >= self.alpha0, "alpha_max", "must be >= alpha0")
        require(self.sigma_max > self.sigma_min, "sigma_max", "must be > sigma_min")
        for name in ("e_centres", "de_centres"):
            for c in getattr(self, name):
                require_in(c, name, -self.centre_offset_max, self.centre_offset_max)
        for inp in ("e", "de"):
            lo, up = getattr(self, f"{inp}_sigma_lower"), getattr(self, f"{inp}_sigma_upper")
            require(
                self.sigma_min <= lo <= self.sigma_max,
                f"{inp}_sigma_lower",
                "must lie in [sigma_min, sigma_max]",
            )
            require(
                lo < up <= self.sigma_max,
                f"{inp}_sigma_upper",
                "must be > the lower width (the q law needs lower and upper MFs to differ) and <= sigma_max",
            )
            centres = getattr(self, f"{inp}_centres")
            require(
                all(a < b for a, b in zip(centres, centres[1:])),
                f"{inp}_centres",
                "must be strictly increasing",
            )


@dataclass
class SMLCState:
    """Everything SMLC learns: gain k, learning rate alpha and the network parameters."""

    k: float
    alpha: float
    net: t2nfc.NetworkParams
    steps: int = 0
    frozen_steps: int = 0

    @classmethod
    def initial(cls, cfg: SMLCConfig) -> SMLCState:
        """The state at t = 0 from the configured initial values."""
        centres, sigmas = [], []
        for centre_list, lower, upper in (
            (cfg.e_centres, cfg.e_sigma_lower, cfg.e_sigma_upper),
            (cfg.de_centres, cfg.de_sigma_lower, cfg.de_sigma_upper),
        ):
            for width in (lower, upper):
                centres += list(centre_list)
                sigmas += [width] * t2nfc.M
        net = t2nfc.NetworkParams(centres, sigmas, [cfg.f0] * t2nfc.M**2, cfg.q0)
        return cls(cfg.k0, cfg.alpha0, net)

    def to_dict(self) -> dict[str, Any]:
        """A plain-JSON view, for checkpoints and telemetry.

        centres and sigmas are nested [input][bound][mf] (input 0: e, 1: e'; bound 0:
        lower, 1: upper); f is nested [i][j], the consequent of rule R_ij.
        """
        m = t2nfc.M
        return {
            "k": self.k,
            "alpha": self.alpha,
            "q": self.net.q,
            "centres": _nest(self.net.centres, (2, 2, m)),
            "sigmas": _nest(self.net.sigmas, (2, 2, m)),
            "f": _nest(self.net.f, (m, m)),
            "steps": self.steps,
            "frozen_steps": self.frozen_steps,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SMLCState:
        """Rebuild from `to_dict` output, checking shapes and values (ValueError otherwise)."""
        m = t2nfc.M
        try:
            centres = np.asarray(data["centres"], dtype=float)
            sigmas = np.asarray(data["sigmas"], dtype=float)
            f = np.asarray(data["f"], dtype=float)
            k, alpha, q = float(data["k"]), float(data["alpha"]), float(data["q"])
            steps, frozen = int(data.get("steps", 0)), int(data.get("frozen_steps", 0))
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"SMLC state: missing or malformed field ({exc})") from exc
        if centres.shape != (2, 2, m) or sigmas.shape != (2, 2, m) or f.shape != (m, m):
            raise ValueError(f"SMLC state: centres/sigmas must be 2x2x{m} and f {m}x{m}")
        values = np.concatenate([centres.ravel(), sigmas.ravel(), f.ravel(), [k, alpha, q]])
        if not np.all(np.isfinite(values)) or np.any(sigmas <= 0) or not 0 <= q <= 1:
            raise ValueError("SMLC state: non-finite values, non-positive widths or q outside [0, 1]")
        net = t2nfc.NetworkParams(centres.ravel().tolist(), sigmas.ravel().tolist(), f.ravel().tolist(), q)
        return cls(k, alpha, net, steps, frozen)


def _nest(flat: list[float], shape: tuple[int, ...]) -> list:
    """A flat list as nested lists of `shape` (row-major, as numpy's reshape; in plain Python:
    the service builds it in its loop every few steps, where numpy's calls cost most)."""
    if len(shape) == 1:
        return list(flat)
    size = len(flat) // shape[0]
    return [_nest(flat[i * size : (i + 1) * size], shape[1:]) for i in range(shape[0])]


_Firing = tuple[float, float, list[float], list[float], list[float], list[float]]
"""What the law computes from the input before the consequents f, which learning needs too:
(s, sgn(s), offsets x - c, w_lower, w_upper, blended), the surface, its smoothed sign and the
network's firing strengths. A plain tuple: it is built every step, a named tuple costs 8 times
as much."""


class SMLC:
    """The paper's controller for an n-th order plant, with saturation and anti-windup."""

    def __init__(self, config: SMLCConfig, u_max: float, state: SMLCState | None = None) -> None:
        require(u_max > 0, "u_max", "must be > 0")
        self.config = config
        self.u_max = u_max
        self.state = state if state is not None else SMLCState.initial(config)
        self._coefficients = surface_coefficients(config.order, config.lam)
        self._needed = max(config.order, 3)
        self._guards = t2nfc.Guards(
            denominator_floor=config.denominator_floor,
            consequent_gain=config.consequent_gain,
            sigma_min=config.sigma_min,
            sigma_max=config.sigma_max,
            centre_offset_max=config.centre_offset_max,
            sigma_ratio_max=config.sigma_ratio_max,
        )
        self._evaluation: Evaluation | None = None
        """The last evaluation, while the state it was made on is unchanged (see `learn`)."""

    def step(self, derivatives: Sequence[float], dt: float, learn: bool = True) -> ControlOutput:
        """One control period: derivatives = (e, e', e'', ...) at least max(n, 3) long.

        learn=False computes the command from the current state without adapting anything
        (a regime whose command is not applied must not learn from it).
        """
        self._evaluation = None
        values = self._checked(derivatives)
        firing = self._fire(values)
        out = self._output(firing)
        if learn:
            self._adapt(values, firing, out, dt)
        return out

    def evaluate(self, derivatives: Sequence[float], dt: float) -> Evaluation:
        """The command on `derivatives` from the current state, nothing learned (`learn` may
        follow, on the same state)."""
        values = self._checked(derivatives)
        firing = self._fire(values)
        evaluation = self._evaluation = Evaluation(values, dt, self._output(firing), firing)
        return evaluation

    def evaluate_tracking(self, derivatives: Sequence[float], dt: float, u: float) -> Evaluation:
        """Shift the consequents so that u_n on `derivatives` equals u (`shift_output`), then
        evaluate. The firing (eqs. 5-12 and 41) does not read the consequents: the one the
        shift is computed from gives the command after it too."""
        values = self._checked(derivatives)
        firing = self._fire(values)
        blended = firing[-1]  # the type-reduced firing: u_n before the shift (eq. 10)
        self.shift_output(u - t2nfc.network_output(self.state.net, blended))
        evaluation = self._evaluation = Evaluation(values, dt, self._output(firing), firing)
        return evaluation

    def learn(self, evaluation: Evaluation) -> ControlOutput:
        """Adapt from `evaluation` and return its output: step(derivatives, dt) on its input,
        without the second evaluation. It must be this controller's last evaluation, with
        nothing changed since (ValueError otherwise: its firing and output would be stale)."""
        if evaluation is not self._evaluation:
            raise ValueError("SMLC.learn needs the controller's last evaluation, on an unchanged state")
        self._evaluation = None
        self._adapt(evaluation.derivatives, evaluation.detail, evaluation.output, evaluation.dt)
        return evaluation.output

    def _checked(self, derivatives: Sequence[float]) -> list[float]:
        """The error derivatives as plain floats (numpy scalars are slow here), if enough and finite."""
        values = list(map(float, derivatives))
        if len(values) < self._needed or not all(map(math.isfinite, values)):
            raise ValueError(f"SMLC needs {self._needed} finite error derivatives, got {values}")
        return values

    def _fire(self, values: list[float]) -> _Firing:
        """The surface, its sign and the firing strengths for error derivatives `values`."""
        net = self.state.net
        s = sliding_surface(values, self._coefficients)  # eq. 12
        sgn = smooth_sign(s, self.config.chi)  # eq. 41
        offsets = t2nfc.input_offsets(net, values[0], values[1])
        w_lower, w_upper = t2nfc.normalised_firing(offsets, net.sigmas)  # eqs. 5-9, 11
        blended = t2nfc.blend(net, w_lower, w_upper)
        return (s, sgn, offsets, w_lower, w_upper, blended)

    def _output(self, firing: _Firing) -> ControlOutput:
        """The command at the current state from `firing` (nothing learned)."""
        st = self.state
        s, sgn, _, _, _, blended = firing
        u_n = t2nfc.network_output(st.net, blended)  # eq. 10
        u_c = st.k * sgn  # eq. 2
        u = u_c + u_n  # eq. 1
        throttle, saturated = saturate(u, self.u_max)
        return ControlOutput(s, u, u_c, u_n, throttle, saturated, st.k, st.alpha, st.net.q)

    def _adapt(self, values: Sequence[float], firing: _Firing, out: ControlOutput, dt: float) -> None:
        """The learning step after command `out`: Euler steps of the laws (eqs. 13-22), then
        of k (eq. 3) and alpha (eq. 23), unless anti-windup holds them."""
        cfg, st = self.config, self.state
        s, sgn, offsets, w_lower, w_upper, blended = firing
        st.steps += 1
        if cfg.freeze_when_saturated and out.saturated and out.u * sgn > 0:
            # Anti-windup: learning would push u further into saturation; hold everything.
            st.frozen_steps += 1
            return
        e, de, dde = values[0], values[1], values[2]
        alpha_sgn = st.alpha * sgn
        t2nfc.learn(
            st.net, (e, de), (de, dde), offsets, w_lower, w_upper, alpha_sgn, dt, self._guards, blended
        )
        if abs(s) >= cfg.dead_zone:  # the dead-zone freezes k and alpha
            st.k = min(cfg.k_max, st.k + dt * cfg.gamma_k * abs(s) / 2.0)  # eq. 3
            st.alpha = min(cfg.alpha_max, st.alpha + dt * cfg.gamma_alpha * abs(s))  # eq. 23

    def shift_output(self, delta: float) -> None:
        """Add delta to u_n by shifting every consequent (normalised firings sum to 1).

        Used for bumpless transfer when the service hands control between regimes.
        """
        self._evaluation = None
        t2nfc.shift(self.state.net, delta)

    def state_dict(self) -> dict[str, Any]:
        """The learned state as plain data (checkpoints, telemetry)."""
        return self.state.to_dict()

    def load_state_dict(self, data: dict[str, Any]) -> None:
        """Resume from `state_dict` output (ValueError if malformed or beyond the caps)."""
        state = SMLCState.from_dict(data)
        problem = _beyond_caps(state, self.config)
        if problem:
            raise ValueError(f"SMLC state outside the configured caps: {problem}")
        self._evaluation = None
        self.state = state


def _beyond_caps(state: SMLCState, cfg: SMLCConfig) -> str | None:
    """Why a loaded state could never have been learned under `cfg` (None if it could)."""
    net = state.net
    checks = (
        (0.0 <= state.k <= cfg.k_max, f"k = {state.k:g} not in 0..k_max {cfg.k_max:g}"),
        (
            0.0 <= state.alpha <= cfg.alpha_max,
            f"alpha = {state.alpha:g} not in 0..alpha_max {cfg.alpha_max:g}",
        ),
        (
            all(cfg.sigma_min <= w <= cfg.sigma_max for w in net.sigmas),
            f"a width is outside sigma_min..sigma_max ({cfg.sigma_min:g}..{cfg.sigma_max:g})",
        ),
        (all(abs(c) <= GAIN_MAX for c in net.centres), f"a centre is beyond +-{GAIN_MAX:g}"),
        (all(abs(f) <= GAIN_MAX for f in net.f), f"a consequent is beyond +-{GAIN_MAX:g}"),
        (
            state.steps >= 0 and 0 <= state.frozen_steps <= state.steps,
            "step counts are negative or inconsistent",
        ),
    )
    return next((why for ok, why in checks if not ok), None)
