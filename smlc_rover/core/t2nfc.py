"""Interval type-2 TSK neuro-fuzzy network (paper eqs. 4-11) and its sliding-mode learning laws
(eqs. 13-22), as pure functions.

The network is tiny (2 inputs x 3 MFs x lower/upper, 9 rules), so it is written in
plain Python floats: at this size that is faster than numpy's per-call overhead.

Layout: the 12 MFs are stored flat, MF m of input i (0: e, 1: e') and bound b
(0: lower, 1: upper) at index (2 i + b) * M + m. The 9 rule consequents f_ij
(eq. 4) are stored flat at i * M + j.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from operator import truediv

M = 3
LOWER, UPPER = 0, 1
GROUPS = 4  # (input, bound) pairs
MF_COUNT = GROUPS * M
N2_CAP = 1e6  # exp(-1e6) is 0 in double precision: capping N^2 there changes no weight


def mf_index(inp: int, bound: int, m: int) -> int:
    """Flat index of MF m of input `inp` (0: e, 1: e') and `bound` (0: lower, 1: upper)."""
    return (2 * inp + bound) * M + m


@dataclass
class NetworkParams:
    """The learnable parameters of the T2NFC: MF centres and widths, consequents f, and q."""

    centres: list[float]
    sigmas: list[float]
    f: list[float]
    q: float


def input_offsets(params: NetworkParams, e: float, de: float) -> list[float]:
    """x - c for every MF, with x = e for input 0's MFs and x = e' for input 1's."""
    c = params.centres
    half = 2 * M
    return [e - ci for ci in c[:half]] + [de - ci for ci in c[half:]]


def normalised_firing(offsets: list[float], sigmas: list[float]) -> tuple[list[float], list[float]]:
    """Normalised lower and upper firing strengths of the 9 rules, each summing to 1 (eqs. 5-11).

    A rule fires exp(-N_1i^2) exp(-N_2j^2) with N = (x - c) / sigma (eqs. 5-9), so the
    normalisation (eq. 11) factorises per input. Each group's exponents are shifted by
    their smallest N^2 before exp (a log-domain normalisation, docs/controller.md): the
    largest factor is exactly 1 and the sums never underflow to 0/0, however far the
    inputs are from the centres.
    """
    # N^2 is capped so that a diverged input gives a zero weight, never inf - inf = NaN.
    n2 = [min(r * r, N2_CAP) for r in map(truediv, offsets, sigmas)]
    factors = []
    for g in range(0, MF_COUNT, M):  # M = 3, unrolled: this is the hot path
        a, b, c = n2[g], n2[g + 1], n2[g + 2]
        smallest = min(a, b, c)
        ea, eb, ec = math.exp(smallest - a), math.exp(smallest - b), math.exp(smallest - c)
        total = ea + eb + ec
        factors.append((ea / total, eb / total, ec / total))
    e_low, e_up, de_low, de_up = factors
    w_lower = [a * b for a in e_low for b in de_low]
    w_upper = [a * b for a in e_up for b in de_up]
    return w_lower, w_upper


def network_output(params: NetworkParams, w_lower: list[float], w_upper: list[float]) -> float:
    """u_n = q sum f_ij w~_ij(lower) + (1 - q) sum f_ij w~_ij(upper) (eq. 10, BMM type reduction)."""
    q = params.q
    return sum(f * (q * a + (1.0 - q) * b) for f, a, b in zip(params.f, w_lower, w_upper))


def floor_magnitude(x: float, floor: float) -> float:
    """x if |x| >= floor, else floor with x's sign (+floor for 0).

    The paper sets "the denominator equal to 0.001 when its calculated value is
    smaller than this threshold"; keeping the sign is our reading, since flipping a
    negative denominator positive would reverse the law's direction.
    """
    return x if abs(x) >= floor else (-floor if x < 0 else floor)


@dataclass(frozen=True)
class Guards:
    """Numerical guards of the learning step (docs/controller.md); none of them is in the paper
    except `floor`, the paper's 0.001 on denominators, and f_gain = 1.

    sigma_min/sigma_max bound the widths (one Euler step of eqs. 17-20 can flip a width
    negative near x = c); reach bounds |x - c| (eqs. 13-16 grow it exponentially while
    sgn(s) < 0); q is kept in [q_min, q_max] = [0, 1] so eq. 10 stays a convex blend.
    f_gain scales eq. 21 (the paper's is 1): see SMLCConfig.consequent_gain.
    """

    floor: float = 0.001
    f_gain: float = 1.0
    sigma_min: float = 1e-6
    sigma_max: float = 20.0
    reach: float = 20.0
    q_min: float = 0.0
    q_max: float = 1.0


def learn(
    params: NetworkParams,
    inputs: tuple[float, float],
    input_rates: tuple[float, float],
    offsets: list[float],
    w_lower: list[float],
    w_upper: list[float],
    alpha_sgn: float,
    dt: float,
    guards: Guards,
) -> None:
    """One Euler step of the sliding-mode learning laws, all driven by alpha * sgn(s), in place.

    inputs = (e, e'), input_rates = (e', e''), offsets = x - c from `input_offsets`,
    w_lower/w_upper from `normalised_firing` (all at the start of the step).
    """
    floor = guards.floor
    q = params.q
    blend = [q * a + (1.0 - q) * b for a, b in zip(w_lower, w_upper)]
    # eq. 22: q' = alpha sgn(s) / (F (W_lower - W_upper)^T), computed with the old F
    q_dot = alpha_sgn / floor_magnitude(
        sum(f * (a - b) for f, a, b in zip(params.f, w_lower, w_upper)), floor
    )
    centres, sigmas = params.centres, params.sigmas
    reach, lo, hi = guards.reach, guards.sigma_min, guards.sigma_max
    half = MF_COUNT // 2
    for i in range(MF_COUNT):
        x, x_dot = (inputs[0], input_rates[0]) if i < half else (inputs[1], input_rates[1])
        o, sigma = offsets[i], sigmas[i]
        # eqs. 13-16: c' = x' + (x - c) alpha sgn(s); |x - c| kept within reach
        new_offset = o - dt * (x_dot + o * alpha_sgn)
        centres[i] = x - (reach if new_offset > reach else max(-reach, new_offset))
        # eqs. 17-20: sigma' = -sigma (1 + (sigma / (x - c))^2) alpha sgn(s)
        r = sigma / (o if abs(o) >= floor else (-floor if o < 0 else floor))  # floor_magnitude
        sigma -= dt * sigma * (1.0 + r * r) * alpha_sgn
        sigmas[i] = hi if sigma > hi else (lo if sigma < lo else sigma)
    # eq. 21: f' = (q W_lower + (1 - q) W_upper) / |q W_lower + (1 - q) W_upper|^2 alpha sgn(s)
    scale = guards.f_gain * dt * alpha_sgn / max(sum(b * b for b in blend), floor)
    params.f = [f + b * scale for f, b in zip(params.f, blend)]
    params.q = min(guards.q_max, max(guards.q_min, q + dt * q_dot))
