"""Sliding surface, spacing policy, estimator and baselines."""

import math
import random
from dataclasses import replace

import numpy as np
import pytest

from smlc_rover.core.baselines import PID, SMC, PIDConfig, SMCConfig
from smlc_rover.core.estimator import (
    FilterConfig,
    KinematicFilter,
    _model_matrices,
    _process_noise,
    _transition,
    steady_state_gain,
)
from smlc_rover.core.spacing import SpacingPolicy, speed_errors
from smlc_rover.core.surface import sliding_surface, smooth_sign, surface_coefficients
from smlc_rover.core.types import Kinematics, Measurement, saturate


@pytest.mark.parametrize(
    "order, lam, expected",
    [
        (2, 2.0, (2.0, 1.0)),  # s = e' + lambda e
        (3, 1.0, (1.0, 2.0, 1.0)),  # s = e'' + 2 e' + e (paper Scenario 1)
        (4, 0.5, (0.125, 0.75, 1.5, 1.0)),  # (d/dt + 1/2)^3
    ],
)
def test_surface_is_the_binomial_expansion_of_eq_12(order, lam, expected):
    assert surface_coefficients(order, lam) == pytest.approx(expected)
    derivatives = [random.Random(order).uniform(-1, 1) for _ in range(order)]
    assert sliding_surface(derivatives, expected) == pytest.approx(
        sum(c * d for c, d in zip(expected, derivatives))
    )


def test_surface_needs_enough_derivatives():
    with pytest.raises(ValueError, match="needs 3"):
        sliding_surface([1.0, 2.0], surface_coefficients(3, 1.0))


def test_smooth_sign_is_eq_41():
    assert smooth_sign(0.05, 0.05) == pytest.approx(0.5)
    assert smooth_sign(-1e9, 0.05) == pytest.approx(-1.0)
    assert smooth_sign(0.0, 0.05) == 0.0


def test_constant_time_headway_error_and_derivatives():
    policy = SpacingPolicy(headway=1.2, standstill=2.0)
    lead = Kinematics(30.0, 5.0, 0.5)
    ego = Kinematics(20.0, 4.0, 0.2, 0.1)
    e, de, dde = policy.errors(lead, ego)
    assert e == pytest.approx(10.0 - 2.0 - 1.2 * 4.0)
    assert de == pytest.approx(1.0 - 1.2 * 0.2)
    assert dde == pytest.approx(0.3 - 1.2 * 0.1)
    assert speed_errors(6.0, ego) == (2.0, -0.2, -0.1)


def test_saturation():
    assert saturate(9.0, 18.0) == (0.5, False)
    assert saturate(40.0, 18.0) == (1.0, True)
    assert saturate(-40.0, 18.0) == (-1.0, True)


def test_estimator_recovers_acceleration_and_jerk_from_noisy_samples():
    """A lead with a sinusoidal acceleration: x, v measured with noise; a, jerk estimated."""
    rng = random.Random(0)
    filt = KinematicFilter(
        FilterConfig(order=4, process_psd=0.1, position_std=0.02, speed_std=0.02, accel_std=1.0)
    )
    dt, errors = 0.01, []
    for k in range(3000):
        t = k * dt
        a, jerk = 0.5 * math.sin(t), 0.5 * math.cos(t)
        x, v = -0.5 * math.sin(t) + 2 * t, -0.5 * math.cos(t) + 2.0
        est = filt.update(Measurement(x + rng.gauss(0, 0.02), v + rng.gauss(0, 0.02)), dt)
        if t > 10:
            errors.append((est.accel - a, est.jerk - jerk, est.speed - v))
    rms = [math.sqrt(sum(e[i] ** 2 for e in errors) / len(errors)) for i in range(3)]
    assert rms[0] < 0.06 and rms[1] < 0.25 and rms[2] < 0.02  # amplitudes 0.5


def test_estimator_predicts_through_missing_channels_and_rejects_bad_dt():
    filt = KinematicFilter(FilterConfig(order=3))
    filt.update(Measurement(0.0, 1.0), 0.01)
    for _ in range(100):
        est = filt.update(Measurement(), 0.01)  # nothing measured: pure prediction
    assert est.position == pytest.approx(1.0, abs=1e-9) and est.speed == pytest.approx(1.0)
    est = filt.update(Measurement(position=1.01), 0.01)  # position only
    assert math.isfinite(est.speed)
    with pytest.raises(ValueError, match="dt must be > 0"):
        filt.update(Measurement(1.0, 1.0), 0.0)
    with pytest.raises(ValueError, match="at least one channel"):
        KinematicFilter(FilterConfig(order=3)).update(Measurement(), 0.01)


@pytest.mark.parametrize("bias_psd", [0.0, 1e-5])
def test_estimator_update_is_the_kalman_steady_state_form(bias_psd: float):
    """Each update is x+ = (I - K H) A x + K z with the steady-state gain K, on every set of
    measured channels (the offset held where the speed comes alone): the matrix form, by
    numpy, against the filter's plain-float rows."""
    config = FilterConfig(order=4, process_psd=10.0, speed_std=0.05, accel_std=0.1, speed_bias_psd=bias_psd)
    filt, dt = KinematicFilter(config), 0.01
    x = np.zeros(config.states)
    rng = random.Random(1)
    filt.update(Measurement(0.0, 0.0, 0.0), dt)
    std = np.array([config.position_std, config.speed_std, config.accel_std])
    for k in range(200):
        channels = [(0, 1, 2), (0, 1), (1,), (0,), (1, 2)][k % 5]
        values = [rng.uniform(-2.0, 2.0) for _ in range(3)]
        measurement = Measurement(*(values[i] if i in channels else math.nan for i in range(3)))
        learns = bias_psd > 0 and 0 in channels and 1 in channels
        z = np.array([values[i] for i in channels])
        kept = config.states if learns or bias_psd == 0 else config.order
        if bias_psd > 0 and not learns and 1 in channels:
            z[channels.index(1)] -= x[config.order]  # the speed corrected by the offset held
        a, q, h, r = _model_matrices(config, dt, channels, std, learns)
        gain = steady_state_gain(a, q, h, r)
        x[:kept] = (np.eye(kept) - gain @ h) @ a @ x[:kept] + gain @ z
        est = filt.update(measurement, dt)
        assert list(est) == pytest.approx(x[: config.order].tolist(), rel=1e-9, abs=1e-12)
    assert filt.speed_bias == pytest.approx(x[config.order] if bias_psd else 0.0, rel=1e-9, abs=1e-12)


def _biased_speed_run(filt: KinematicFilter, offset: float, seconds: float) -> tuple[float, float]:
    """A vehicle speeding up from 1 to 2 m/s then cruising; its speed channel reads `offset`
    m/s off the truth, its position the truth. The filter's speed error at the end, and
    the largest over the last 10 s."""
    dt, x, worst = 0.01, 0.0, 0.0
    for k in range(int(seconds / dt)):
        t = k * dt
        v, a = 1.0 + min(t, 20.0) / 20.0, 0.05 if t < 20.0 else 0.0
        x += v * dt
        est = filt.update(Measurement(x, v + offset, a), dt)
        if t > seconds - 10.0:
            worst = max(worst, abs(est.speed - v))
    return est.speed - v, worst


def test_estimator_learns_the_offset_of_a_biased_speed_from_the_position():
    """ArduPilot's vx read 0.022 m/s low while its position advanced at the true rate: with
    speed_bias_psd the filter's speed follows the position's slope; without, it is biased."""
    config = FilterConfig(order=4, process_psd=10.0, speed_std=0.05, accel_std=0.1)
    _, biased = _biased_speed_run(KinematicFilter(config), -0.022, 60.0)
    learning = KinematicFilter(replace(config, speed_bias_psd=1e-5))
    error, worst = _biased_speed_run(learning, -0.022, 60.0)
    assert biased > 0.005  # the filter without the offset trusts the low speed
    assert worst < 0.001 and abs(error) < 0.001
    assert learning.speed_bias == pytest.approx(-0.022, abs=0.001)
    held = learning.speed_bias
    for _ in range(50):  # speed alone cannot tell an offset from a speed: the offset is held
        est = learning.update(Measurement(speed=2.0 - 0.022), 0.01)
    assert learning.speed_bias == held and est.speed == pytest.approx(2.0, abs=0.002)
    assert KinematicFilter(config).speed_bias == 0.0
    with pytest.raises(ValueError, match="speed_bias_psd"):
        FilterConfig(speed_bias_psd=-1.0)


def test_pid_law_and_conditional_integration():
    pid = PID(PIDConfig(kp=2.0, ki=1.0, kd=0.5), u_max=10.0)
    out = pid.step((1.0, 2.0), 0.1)
    assert out.u == pytest.approx(2.0 * 1.0 + 0.5 * 2.0)
    assert pid.integral == pytest.approx(0.1)
    pid.step((100.0, 0.0), 0.1)  # saturated and pushing further: integral holds
    assert pid.integral == pytest.approx(0.1)
    pid.shift_output(0.5)
    assert pid.step((0.0, 0.0), 0.1).u == pytest.approx(1.0 * (0.1 + 0.5))


def test_smc_is_the_conventional_term_alone():
    cfg = SMCConfig()
    smc = SMC(cfg, u_max=18.0)
    out = smc.step((0.3, 0.1, 0.0), 0.01)
    s = 0.0 + 2 * 0.1 + 0.3
    assert out.u == pytest.approx(cfg.k0 * s / (s + cfg.chi)) and out.u_n == 0.0
    assert smc.k == pytest.approx(cfg.k0 + 0.01 * cfg.gamma_k * s / 2)


@pytest.mark.parametrize("order, measured", [(4, (0, 1, 2)), (3, (0, 1)), (3, (0,)), (4, (0,))])
def test_steady_state_gain_is_the_limit_of_the_riccati_recursion(order, measured):
    """The doubling algorithm agrees with 20000 plain Kalman updates."""
    a, q = _transition(order, 0.01), _process_noise(order, 0.01, 10.0)
    h = np.zeros((len(measured), order))
    h[np.arange(len(measured)), list(measured)] = 1.0
    r = np.diag([0.02**2] * len(measured))
    p = np.eye(order)
    for _ in range(20000):
        prior = a @ p @ a.T + q
        gain = prior @ h.T @ np.linalg.inv(h @ prior @ h.T + r)
        p = (np.eye(order) - gain @ h) @ prior
    assert np.allclose(steady_state_gain(a, q, h, r), gain, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("make", [lambda: PID(PIDConfig(ki=3.0), 18.0), lambda: SMC(SMCConfig(), 18.0)])
def test_baselines_evaluate_track_and_learn_as_their_steps(make):
    """AdaptiveCruise's interface on a baseline: evaluate, evaluate tracking an applied u, then
    learn, against a twin that steps; outputs and states identical."""
    ctl, twin = make(), make()
    rng = random.Random(4)
    for i in range(300):
        errors = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1))
        if i % 2:
            evaluation = ctl.evaluate(errors, 0.01)
        else:
            applied = rng.uniform(-5, 5)
            evaluation = ctl.evaluate_tracking(errors, 0.01, applied)
            twin.shift_output(applied - twin.step(errors, 0.01, learn=False).u_n)
        assert evaluation.output == twin.step(errors, 0.01, learn=False)
        if i % 3:
            assert ctl.learn(evaluation) == twin.step(errors, 0.01)
        assert ctl.state_dict() == twin.state_dict()
