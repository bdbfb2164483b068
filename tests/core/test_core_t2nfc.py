"""The T2NFC and its learning laws against the paper's appendix (eqs. 47-57)."""

import math
import random

import pytest

from smlc_rover.core import t2nfc

UNCLAMPED = t2nfc.Guards(
    denominator_floor=1e-300,
    sigma_min=0.0,
    sigma_max=math.inf,
    centre_offset_max=math.inf,
    q_min=-math.inf,
    q_max=math.inf,
)


def random_network(rng: random.Random) -> t2nfc.NetworkParams:
    """A well-conditioned network: lower MFs narrower than upper, random consequents."""
    centres, sigmas = [], []
    for _inp in range(2):
        base = sorted(rng.uniform(-2, 2) for _ in range(t2nfc.M))
        for bound in (t2nfc.LOWER, t2nfc.UPPER):
            centres += [c + rng.uniform(-0.1, 0.1) for c in base]
            sigmas += [rng.uniform(0.5, 1.0) * (1.0 if bound == t2nfc.LOWER else 2.0) for _ in base]
    f = [rng.uniform(-3, 3) for _ in range(t2nfc.M**2)]
    return t2nfc.NetworkParams(centres, sigmas, f, rng.uniform(0.2, 0.8))


def output_at(net: t2nfc.NetworkParams, e: float, de: float) -> float:
    w_lower, w_upper = t2nfc.normalised_firing(t2nfc.input_offsets(net, e, de), net.sigmas)
    return t2nfc.network_output(net, t2nfc.blend(net, w_lower, w_upper))


def advance(net, e, de, dde, alpha_sgn, dt):
    """One unclamped learning step, with the inputs advanced consistently with their rates."""
    offsets = t2nfc.input_offsets(net, e, de)
    w_lower, w_upper = t2nfc.normalised_firing(offsets, net.sigmas)
    t2nfc.learn(net, (e, de), (de, dde), offsets, w_lower, w_upper, alpha_sgn, dt, UNCLAMPED)
    return e + de * dt, de + dde * dt


@pytest.mark.parametrize("seed", range(20))
def test_appendix_identity_un_dot_is_two_alpha_sgn(seed):
    """Appendix eq. 57: with the laws unclamped, d(u_n)/dt = 2 alpha sgn(s)."""
    rng = random.Random(seed)
    net = random_network(rng)
    e, de, dde = rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)
    alpha_sgn = rng.uniform(0.5, 5.0) * rng.choice((-1.0, 1.0)) * rng.uniform(0.1, 1.0)
    dt = 1e-7
    before = output_at(net, e, de)
    e1, de1 = advance(net, e, de, dde, alpha_sgn, dt)
    rate = (output_at(net, e1, de1) - before) / dt
    assert rate == pytest.approx(2.0 * alpha_sgn, rel=2e-3)


@pytest.mark.parametrize("seed", range(10))
def test_every_membership_function_has_n_n_dot_equal_alpha_sgn(seed):
    """Appendix eq. 54: N N' = alpha sgn(s) for all 12 lower and upper MFs."""
    rng = random.Random(100 + seed)
    net = random_network(rng)
    e, de, dde = rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1)
    alpha_sgn = rng.uniform(-3, 3)
    dt = 1e-9
    n_before = [o / s for o, s in zip(t2nfc.input_offsets(net, e, de), net.sigmas)]
    e1, de1 = advance(net, e, de, dde, alpha_sgn, dt)
    n_after = [o / s for o, s in zip(t2nfc.input_offsets(net, e1, de1), net.sigmas)]
    for n0, n1 in zip(n_before, n_after):
        assert (n1 * n1 - n0 * n0) / (2 * dt) == pytest.approx(alpha_sgn, rel=2e-3, abs=1e-5)


@pytest.mark.parametrize("far", [0.0, 3.0, 40.0, 1e3, 1e8, 1e200])
def test_normalised_firing_sums_to_one_and_never_underflows(far):
    net = random_network(random.Random(7))
    for e, de in ((far, 0.0), (-far, far), (far, -far)):
        w_lower, w_upper = t2nfc.normalised_firing(t2nfc.input_offsets(net, e, de), net.sigmas)
        for w in (w_lower, w_upper):
            assert all(math.isfinite(v) and 0.0 <= v <= 1.0 for v in w)
            assert sum(w) == pytest.approx(1.0, abs=1e-12)
            assert max(w) > 0.0


def test_firing_is_the_product_of_gaussian_memberships():
    """Eqs. 5-9 and 11 computed naively agree with the log-domain implementation."""
    net = random_network(random.Random(3))
    e, de = 0.3, -0.4
    w_lower, w_upper = t2nfc.normalised_firing(t2nfc.input_offsets(net, e, de), net.sigmas)
    for bound, got in ((t2nfc.LOWER, w_lower), (t2nfc.UPPER, w_upper)):
        raw = []
        for i in range(t2nfc.M):
            mu1 = math.exp(
                -(
                    ((e - net.centres[t2nfc.mf_index(0, bound, i)]) / net.sigmas[t2nfc.mf_index(0, bound, i)])
                    ** 2
                )
            )
            for j in range(t2nfc.M):
                mu2 = math.exp(
                    -(
                        (
                            (de - net.centres[t2nfc.mf_index(1, bound, j)])
                            / net.sigmas[t2nfc.mf_index(1, bound, j)]
                        )
                        ** 2
                    )
                )
                raw.append(mu1 * mu2)
        total = sum(raw)
        assert got == pytest.approx([r / total for r in raw], rel=1e-9)


def test_output_is_the_bmm_blend_of_lower_and_upper():
    """Eq. 10: q = 1 gives the lower-firing output, q = 0 the upper one."""
    net = random_network(random.Random(5))
    w_lower, w_upper = t2nfc.normalised_firing(t2nfc.input_offsets(net, 0.1, 0.2), net.sigmas)
    lower = sum(f * w for f, w in zip(net.f, w_lower))
    upper = sum(f * w for f, w in zip(net.f, w_upper))
    for q, expected in ((1.0, lower), (0.0, upper), (0.25, 0.25 * lower + 0.75 * upper)):
        net.q = q
        assert t2nfc.network_output(net, t2nfc.blend(net, w_lower, w_upper)) == pytest.approx(expected)


@pytest.mark.parametrize("x, expected", [(0.0, 1e-3), (5e-4, 1e-3), (-5e-4, -1e-3), (0.2, 0.2), (-0.2, -0.2)])
def test_floor_keeps_the_sign_of_small_denominators(x, expected):
    assert t2nfc.floor_magnitude(x, 1e-3) == expected


def _width_after_one_step(ratio_max: float) -> tuple[float, float]:
    """A wide MF whose centre sits 1e-4 from the input, one learning step with a small
    alpha sgn(s) > 0: (width before, width after), with `sigma_ratio_max` = ratio_max."""
    net = t2nfc.NetworkParams([0.0] * t2nfc.MF_COUNT, [20.0] * t2nfc.MF_COUNT, [0.0] * t2nfc.M**2, 0.5)
    e, de = 1e-4, 1e-4
    offsets = t2nfc.input_offsets(net, e, de)
    w_lower, w_upper = t2nfc.normalised_firing(offsets, net.sigmas)
    guards = t2nfc.Guards(sigma_min=1e-6, sigma_max=20.0, sigma_ratio_max=ratio_max)
    t2nfc.learn(net, (e, de), (0.0, 0.0), offsets, w_lower, w_upper, 0.02, 0.01, guards)
    return 20.0, net.sigmas[0]


def test_the_ratio_cap_keeps_one_step_from_collapsing_a_width():
    """Eqs. 17-20 at x ~ c: (sigma / (x - c))^2 is huge and one Euler step takes a width from
    sigma_max to sigma_min (the learned output jumps); with |sigma / (x - c)| capped at 1
    the width moves by at most 2 alpha |sgn| dt of itself."""
    before, uncapped = _width_after_one_step(1e6)
    assert uncapped == 1e-6  # collapsed onto sigma_min in one step
    before, capped = _width_after_one_step(1.0)
    assert capped == pytest.approx(before * (1.0 - 2.0 * 0.02 * 0.01))


def _reference_firing(offsets, sigmas):
    """Eqs. 5-11 as plainly as they read: N^2 per MF (capped), each group shifted by its
    smallest N^2, normalised, then the products of the two inputs' factors."""
    n2 = [min(n * n, t2nfc.N2_CAP) for n in (o / s for o, s in zip(offsets, sigmas))]  # N * N, not N**2
    groups = []
    for g in range(t2nfc.GROUPS):
        group = n2[g * t2nfc.M : (g + 1) * t2nfc.M]
        raw = [math.exp(min(group) - v) for v in group]
        groups.append([r / sum(raw) for r in raw])
    e_low, e_up, de_low, de_up = groups
    return [a * b for a in e_low for b in de_low], [a * b for a in e_up for b in de_up]


def test_the_written_out_network_pieces_equal_plain_comprehensions_bit_for_bit():
    """input_offsets, normalised_firing, blend, the consequent update and shift are written out for
    M = 3 (speed): they must give the very floats of the plain formulation, far inputs too."""
    rng = random.Random(11)
    for _ in range(1000):
        net = random_network(rng)
        reach = rng.choice((1.0, 10.0, 1e4))
        e, de = rng.uniform(-reach, reach), rng.uniform(-reach, reach)
        offsets = t2nfc.input_offsets(net, e, de)
        assert offsets == [e - c for c in net.centres[:6]] + [de - c for c in net.centres[6:]]
        w_lower, w_upper = t2nfc.normalised_firing(offsets, net.sigmas)
        assert (w_lower, w_upper) == _reference_firing(offsets, net.sigmas)
        q = net.q
        blended = t2nfc.blend(net, w_lower, w_upper)
        assert blended == [q * a + (1.0 - q) * b for a, b in zip(w_lower, w_upper)]
        before, scale = list(net.f), rng.uniform(-2, 2)
        assert t2nfc._plus_scaled(net.f, blended, scale) == [f + b * scale for f, b in zip(before, blended)]
        t2nfc.shift(net, scale)
        assert net.f == [f + scale for f in before]
