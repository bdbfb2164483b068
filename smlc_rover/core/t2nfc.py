"""Interval type-2 TSK neuro-fuzzy network (paper eqs. 4-11) and its sliding-mode learning laws
(eqs. 13-22), as pure functions.

The network is tiny (2 inputs x 3 MFs x lower/upper, 9 rules), so it is written in
plain Python floats: at this size that is faster than numpy's per-call overhead.

Layout: the 12 MFs are stored flat, MF m of input i (0: e, 1: e') and bound b
(0: lower, 1: upper) at index (2 i + b) * M + m. The 9 rule consequents f_ij
(eq. 4) are stored flat at i * M + j.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import exp
from operator import mul, sub

from smlc_rover.settings import GAIN_MAX

M = 3  # MFs per input (the paper's I = J = 3); the pieces below are written out for it
Triple = tuple[float, float, float]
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
    """x - c for every MF, with x = e for input 0's six MFs and x = e' for input 1's (written
    out for the 12 MFs: a comprehension or a map costs twice as much at this size)."""
    c0, c1, c2, c3, c4, c5, c6, c7, c8, c9, c10, c11 = params.centres
    return [
        e - c0,
        e - c1,
        e - c2,
        e - c3,
        e - c4,
        e - c5,
        de - c6,
        de - c7,
        de - c8,
        de - c9,
        de - c10,
        de - c11,
    ]


def normalised_firing(offsets: list[float], sigmas: list[float]) -> tuple[list[float], list[float]]:
    """Normalised lower and upper firing strengths of the 9 rules, each summing to 1 (eqs. 5-11).

    A rule fires exp(-N_1i^2) exp(-N_2j^2) with N = (x - c) / sigma (eqs. 5-9), so the
    normalisation (eq. 11) factorises per input. Each group's exponents are shifted by
    their smallest N^2 before exp (a log-domain normalisation, docs/controller.md): the
    largest factor is exactly 1 and the sums never underflow to 0/0, however far the
    inputs are from the centres.
    """
    # The groups (input, bound) in flat order, M = 3 MFs each.
    e_low = _group_factors(offsets, sigmas, 0)
    e_up = _group_factors(offsets, sigmas, M)
    de_low = _group_factors(offsets, sigmas, 2 * M)
    de_up = _group_factors(offsets, sigmas, 3 * M)
    return _rule_products(e_low, de_low), _rule_products(e_up, de_up)


def _rule_products(a: Triple, b: Triple) -> list[float]:
    """a_i b_j of the M x M rules R_ij in rule order i * M + j (written out for M = 3: a
    comprehension costs twice as much at this size)."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    return [a0 * b0, a0 * b1, a0 * b2, a1 * b0, a1 * b1, a1 * b2, a2 * b0, a2 * b1, a2 * b2]


def blend(params: NetworkParams, w_lower: list[float], w_upper: list[float]) -> list[float]:
    """q w~_ij(lower) + (1 - q) w~_ij(upper) of every rule: eq. 10's type-reduced firing
    (written out for the M x M = 9 rules, as `_rule_products`)."""
    q = params.q
    p = 1.0 - q
    lo0, lo1, lo2, lo3, lo4, lo5, lo6, lo7, lo8 = w_lower
    up0, up1, up2, up3, up4, up5, up6, up7, up8 = w_upper
    return [
        q * lo0 + p * up0,
        q * lo1 + p * up1,
        q * lo2 + p * up2,
        q * lo3 + p * up3,
        q * lo4 + p * up4,
        q * lo5 + p * up5,
        q * lo6 + p * up6,
        q * lo7 + p * up7,
        q * lo8 + p * up8,
    ]


def _plus_scaled(y: list[float], x: list[float], a: float) -> list[float]:
    """y_k + x_k a for the M x M = 9 rules (written out, as `_rule_products`)."""
    y0, y1, y2, y3, y4, y5, y6, y7, y8 = y
    x0, x1, x2, x3, x4, x5, x6, x7, x8 = x
    return [
        y0 + x0 * a,
        y1 + x1 * a,
        y2 + x2 * a,
        y3 + x3 * a,
        y4 + x4 * a,
        y5 + x5 * a,
        y6 + x6 * a,
        y7 + x7 * a,
        y8 + x8 * a,
    ]


def shift(params: NetworkParams, delta: float) -> None:
    """Add delta to every consequent f_ij, in place: u_n (eq. 10) moves by delta, since the
    normalised firings sum to 1 (written out for the M x M = 9 rules, as `_rule_products`)."""
    f0, f1, f2, f3, f4, f5, f6, f7, f8 = params.f
    params.f = [
        f0 + delta,
        f1 + delta,
        f2 + delta,
        f3 + delta,
        f4 + delta,
        f5 + delta,
        f6 + delta,
        f7 + delta,
        f8 + delta,
    ]


def _group_factors(offsets: list[float], sigmas: list[float], first: int) -> Triple:
    """The M = 3 factors exp(-N^2) of the group whose MFs start at flat index `first`,
    shifted by the group's smallest N^2 and normalised to sum 1 (written out for M = 3)."""
    i, j, k = first, first + 1, first + 2
    a, b, c = offsets[i] / sigmas[i], offsets[j] / sigmas[j], offsets[k] / sigmas[k]  # N
    a, b, c = a * a, b * b, c * c
    # N^2 is capped so that a diverged input gives a zero weight, never inf - inf = NaN
    # (min(N^2, N2_CAP) written out: the same value, NaN included, without a call per MF).
    a = N2_CAP if a > N2_CAP else a
    b = N2_CAP if b > N2_CAP else b
    c = N2_CAP if c > N2_CAP else c
    # min(a, b, c) written out (the same value, NaN included, without the call)
    smallest = b if b < a else a
    smallest = c if c < smallest else smallest
    ea, eb, ec = exp(smallest - a), exp(smallest - b), exp(smallest - c)
    total = ea + eb + ec
    return ea / total, eb / total, ec / total


def network_output(params: NetworkParams, blended: list[float]) -> float:
    """u_n = q sum f_ij w~_ij(lower) + (1 - q) sum f_ij w~_ij(upper) (eq. 10, BMM type reduction),
    as sum f_ij b_ij with b = `blend(params, w_lower, w_upper)`."""
    return sum(map(mul, params.f, blended))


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
    except `denominator_floor`, the paper's 0.001 on denominators, and consequent_gain = 1.

    sigma_min/sigma_max bound the widths (one Euler step of eqs. 17-20 can flip a width
    negative near x = c); centre_offset_max bounds |x - c| (eqs. 13-16 grow it exponentially while
    sgn(s) < 0); q is kept in [q_min, q_max] = [0, 1] so eq. 10 stays a convex blend.
    consequent_gain scales eq. 21 (the paper's is 1): see SMLCConfig.consequent_gain.
    """

    denominator_floor: float = 0.001
    consequent_gain: float = 1.0
    sigma_min: float = 1e-6
    sigma_max: float = 20.0
    centre_offset_max: float = 20.0
    q_min: float = 0.0
    q_max: float = 1.0
    sigma_ratio_max: float = GAIN_MAX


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
    blended: list[float] | None = None,
) -> None:
    """One Euler step of the sliding-mode learning laws, all driven by alpha * sgn(s), in place.

    inputs = (e, e'), input_rates = (e', e''), offsets = x - c from `input_offsets`,
    w_lower/w_upper from `normalised_firing` (all at the start of the step); blended:
    `blend(params, w_lower, w_upper)` if the caller has it already.
    """
    floor = guards.denominator_floor
    q = params.q
    if blended is None:
        blended = blend(params, w_lower, w_upper)
    # eq. 22: q' = alpha sgn(s) / (F (W_lower - W_upper)^T), computed with the old F
    q_dot = alpha_sgn / floor_magnitude(sum(map(mul, params.f, map(sub, w_lower, w_upper))), floor)
    centres, sigmas = params.centres, params.sigmas
    reach, lo, hi = guards.centre_offset_max, guards.sigma_min, guards.sigma_max
    ratio_max = guards.sigma_ratio_max
    # The bounds' negatives, once a step rather than twice per MF (-x is exact).
    neg_reach, neg_floor, neg_ratio_max = -reach, -floor, -ratio_max
    half = MF_COUNT // 2
    for first, x, x_dot in ((0, inputs[0], input_rates[0]), (half, inputs[1], input_rates[1])):
        for i in range(first, first + half):  # input 0's MFs (x = e), then input 1's (x = e')
            o, sigma = offsets[i], sigmas[i]
            # eqs. 13-16: c' = x' + (x - c) alpha sgn(s); |x - c| kept within reach
            # (the clamp is min(reach, max(-reach, new_offset)) written out)
            new_offset = o - dt * (x_dot + o * alpha_sgn)
            centres[i] = x - (
                reach if new_offset > reach else (new_offset if new_offset > neg_reach else neg_reach)
            )
            # eqs. 17-20: sigma' = -sigma (1 + (sigma / (x - c))^2) alpha sgn(s)
            # (the divisor is floor_magnitude(o, floor) written out; |sigma / (x - c)| is
            # capped at sigma_ratio_max, so one step cannot collapse a width at x ~ c)
            r = sigma / (o if o >= floor or o <= neg_floor else (neg_floor if o < 0 else floor))
            r = ratio_max if r > ratio_max else (neg_ratio_max if r < neg_ratio_max else r)
            sigma -= dt * sigma * (1.0 + r * r) * alpha_sgn
            sigmas[i] = hi if sigma > hi else (lo if sigma < lo else sigma)
    # eq. 21: f' = (q W_lower + (1 - q) W_upper) / |q W_lower + (1 - q) W_upper|^2 alpha sgn(s)
    # (max(squares, floor) written out, and below min(q_max, max(q_min, q)): the same values)
    squares = sum(map(mul, blended, blended))
    scale = guards.consequent_gain * dt * alpha_sgn / (floor if floor > squares else squares)
    params.f = _plus_scaled(params.f, blended, scale)
    q += dt * q_dot
    q = q if q > guards.q_min else guards.q_min
    params.q = q if q < guards.q_max else guards.q_max
