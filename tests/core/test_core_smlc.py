"""SMLC controller: guards, invariants, state round trip, anti-windup, bumpless shift."""

import json
import math
import random

import pytest

from smlc_rover.core.smlc import SMLC, SMLCConfig, SMLCState
from smlc_rover.settings import ConfigError, from_mapping

U_MAX = 18.0


def hostile_sequence(rng: random.Random, n: int):
    """Error signals mixing calm, large, tiny and exactly-on-centre values."""
    for _ in range(n):
        kind = rng.random()
        if kind < 0.5:
            yield tuple(rng.gauss(0, 0.2) for _ in range(3))
        elif kind < 0.7:
            yield tuple(rng.uniform(-50, 50) for _ in range(3))
        elif kind < 0.9:
            yield (0.0, 0.0, rng.uniform(-1, 1))
        else:
            yield tuple(rng.choice((-1.0, 0.0, 1.0)) for _ in range(3))


@pytest.mark.parametrize("seed", range(8))
def test_q_in_unit_interval_widths_in_bounds_and_everything_finite(seed):
    cfg = SMLCConfig()
    ctl = SMLC(cfg, U_MAX)
    rng = random.Random(seed)
    for errors in hostile_sequence(rng, 3000):
        frozen = ctl.state.frozen_steps
        out = ctl.step(errors, 0.01)
        learned = ctl.state.frozen_steps == frozen
        net = ctl.state.net
        assert 0.0 <= net.q <= 1.0
        assert all(cfg.sigma_min <= s <= cfg.sigma_max for s in net.sigmas)
        assert all(math.isfinite(v) for v in (*net.centres, *net.f, out.u, out.u_n, out.u_c))
        assert not learned or all(
            abs(x - c) <= cfg.centre_offset_max + 1e-9
            for x, c in zip([errors[0]] * 6 + [errors[1]] * 6, net.centres)
        )
        assert -1.0 <= out.throttle <= 1.0
        assert ctl.state.k <= cfg.k_max and ctl.state.alpha <= cfg.alpha_max


def test_output_composition_and_conventional_term():
    """u = u_c + u_n (eq. 1), u_c = k s / (|s| + chi) (eqs. 2, 41), s of eq. 12 for n = 3."""
    cfg = SMLCConfig(lam=1.5)
    ctl = SMLC(cfg, U_MAX)
    e, de, dde = 0.2, -0.1, 0.05
    out = ctl.step((e, de, dde), 0.01)
    s = dde + 2 * 1.5 * de + 1.5**2 * e
    assert out.s == pytest.approx(s)
    assert out.u_c == pytest.approx(cfg.k0 * s / (abs(s) + cfg.chi))
    assert out.u_n == pytest.approx(cfg.f0)
    assert out.u == pytest.approx(out.u_c + out.u_n)
    assert out.throttle == pytest.approx(out.u / U_MAX)


def test_gain_and_learning_rate_follow_eqs_3_and_23_outside_the_dead_zone():
    cfg = SMLCConfig()
    ctl = SMLC(cfg, U_MAX)
    dt = 0.01
    out = ctl.step((0.3, 0.0, 0.0), dt)
    assert ctl.state.k == pytest.approx(cfg.k0 + dt * cfg.gamma_k * abs(out.s) / 2)
    assert ctl.state.alpha == pytest.approx(cfg.alpha0 + dt * cfg.gamma_alpha * abs(out.s))


def test_dead_zone_freezes_k_and_alpha():
    cfg = SMLCConfig(dead_zone=0.01)
    ctl = SMLC(cfg, U_MAX)
    for _ in range(100):
        ctl.step((0.001, 0.0, 0.0), 0.01)  # s = 0.001 < dead-zone
    assert ctl.state.k == cfg.k0 and ctl.state.alpha == cfg.alpha0


def test_no_learning_while_saturated_and_pushing_further():
    ctl = SMLC(SMLCConfig(f0=30.0), U_MAX)  # u_n = 30 > u_max
    before = ctl.state.to_dict()
    out = ctl.step((1.0, 0.0, 0.0), 0.01)  # s > 0 pushes further up
    assert out.saturated and out.throttle == 1.0
    assert ctl.state.to_dict()["f"] == before["f"] and ctl.state.frozen_steps == 1
    ctl.step((-1.0, 0.0, 0.0), 0.01)  # s < 0 pulls back: learning resumes
    assert ctl.state.to_dict()["f"] != before["f"]


def test_learning_while_saturated_when_anti_windup_is_off():
    ctl = SMLC(SMLCConfig(f0=30.0, freeze_when_saturated=False), U_MAX)
    before = ctl.state.to_dict()["f"]
    ctl.step((1.0, 0.0, 0.0), 0.01)
    assert ctl.state.to_dict()["f"] != before


def test_state_round_trips_through_plain_json():
    ctl = SMLC(SMLCConfig(), U_MAX)
    for errors in hostile_sequence(random.Random(1), 500):
        ctl.step(errors, 0.01)
    data = json.loads(json.dumps(ctl.state.to_dict()))
    restored = SMLC(SMLCConfig(), U_MAX, SMLCState.from_dict(data))
    assert restored.state.to_dict() == ctl.state.to_dict()
    probe = (0.05, -0.02, 0.01)
    assert restored.step(probe, 0.01) == ctl.step(probe, 0.01)


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda d: d.pop("k"), "missing"),
        (lambda d: d.update(q=1.5), "q outside"),
        (lambda d: d.update(f=[[0.0] * 3] * 2), "3x3"),
        (lambda d: d["sigmas"][0][0].__setitem__(0, -1.0), "non-positive"),
        (lambda d: d.update(alpha=float("nan")), "non-finite"),
    ],
)
def test_bad_state_is_refused_with_a_reason(mutate, message):
    data = SMLCState.initial(SMLCConfig()).to_dict()
    mutate(data)
    with pytest.raises(ValueError, match=message):
        SMLCState.from_dict(data)


def test_shift_output_moves_u_n_by_exactly_delta():
    ctl = SMLC(SMLCConfig(), U_MAX)
    for errors in hostile_sequence(random.Random(2), 200):
        ctl.step(errors, 0.01)
    probe = (0.01, 0.02, 0.0)
    saved = ctl.state.to_dict()
    before = ctl.step(probe, 0.01).u_n
    ctl.state = SMLCState.from_dict(saved)
    ctl.shift_output(1.25)
    assert ctl.step(probe, 0.01).u_n == pytest.approx(before + 1.25)


def test_evaluate_track_and_learn_give_what_steps_give():
    """AdaptiveCruise's pattern (evaluate, or evaluate tracking an applied u, then learn from
    the winner's evaluation) against a twin that steps: outputs and learned states identical."""
    ctl, twin = SMLC(SMLCConfig(), U_MAX), SMLC(SMLCConfig(), U_MAX)
    for i, errors in enumerate(hostile_sequence(random.Random(5), 400)):
        if i % 2:
            evaluation = ctl.evaluate(errors, 0.01)
        else:
            applied = 0.5 * (i % 7) - 1.0
            evaluation = ctl.evaluate_tracking(errors, 0.01, applied)
            twin.shift_output(applied - twin.step(errors, 0.01, learn=False).u_n)
        assert evaluation.output == twin.step(errors, 0.01, learn=False)
        if i % 3:  # and now and then a regime that stays idle for the next input
            assert ctl.learn(evaluation) == twin.step(errors, 0.01) == evaluation.output
        assert ctl.state.to_dict() == twin.state.to_dict()


def test_learning_from_a_stale_evaluation_is_refused():
    ctl = SMLC(SMLCConfig(), U_MAX)
    errors = (0.1, 0.0, 0.0)
    for change in (
        lambda: ctl.shift_output(0.5),
        lambda: ctl.step(errors, 0.01),
        lambda: ctl.evaluate(errors, 0.01),
    ):
        evaluation = ctl.evaluate(errors, 0.01)
        change()
        with pytest.raises(ValueError, match="last evaluation"):
            ctl.learn(evaluation)
    evaluation = ctl.evaluate(errors, 0.01)
    ctl.learn(evaluation)
    with pytest.raises(ValueError, match="last evaluation"):  # an evaluation is learned from once
        ctl.learn(evaluation)


@pytest.mark.parametrize("bad", [(math.nan, 0.0, 0.0), (0.0, math.inf, 0.0), (0.0, 0.0)])
def test_non_finite_or_short_error_signals_are_rejected(bad):
    with pytest.raises(ValueError, match="finite error derivatives"):
        SMLC(SMLCConfig(), U_MAX).step(bad, 0.01)


@pytest.mark.parametrize(
    "data, key",
    [
        ({"lam": 0.0}, "smlc.lam"),
        ({"q0": 2.0}, "smlc.q0"),
        ({"e_sigma_upper": 0.1}, "smlc.e_sigma_upper"),
        ({"de_centres": [1.0, 0.0, -1.0]}, "smlc.de_centres"),
        ({"e_centres": [0.0, 1.0]}, "smlc.e_centres"),
        ({"k_max": 0.5}, "smlc.k_max"),
        ({"order": 1}, "smlc.order"),
        ({"gamma_k": "fast"}, "smlc.gamma_k"),
        ({"unknown": 1}, "smlc.unknown"),
    ],
)
def test_bad_config_names_the_key(data, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        from_mapping(SMLCConfig, data, "smlc")
