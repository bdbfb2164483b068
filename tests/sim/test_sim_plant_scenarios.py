"""The paper's plants, the lead trajectories, noise and the typed settings."""

import math
import random
import statistics

import numpy as np
import pytest

from smlc_rover.settings import ConfigError, from_mapping, merge_overrides, parse_override
from smlc_rover.world.disturbance import Disturbance
from smlc_rover.world.noise import SnrNoise
from smlc_rover.world.plant import LongitudinalVehicle, Scenario2Plant, VehicleParams, rk4_step, rk4_step_3
from smlc_rover.world.scenarios import SCENARIOS, CutInLead, PaperLead, TableLead

NO_DISTURBANCE = Disturbance(offset=0.0, amplitude=0.0)


def test_vehicle_reaches_the_drag_limited_speed():
    """At constant u and d = 0 the paper's model settles at k_a v^2 = u."""
    car = LongitudinalVehicle(VehicleParams())
    for i in range(6000):
        car.advance(2.0, i * 0.01, 0.01, NO_DISTURBANCE, 2)
    _, v, a = car.state
    assert v == pytest.approx(math.sqrt(2.0 / 0.26), rel=1e-3) and abs(a) < 1e-3


def test_disturbance_offset_shifts_the_equilibrium_by_m_tau_d():
    car = LongitudinalVehicle(VehicleParams())
    for i in range(6000):
        car.advance(2.0, i * 0.01, 0.01, Disturbance(offset=1.0, amplitude=0.0), 2)
    assert car.state[1] == pytest.approx(math.sqrt((2.0 + 9.0 * 0.1 * 1.0) / 0.26), rel=1e-3)


def test_the_three_state_rk4_is_the_generic_one_bit_for_bit():
    """rk4_step_3 writes rk4_step out for three states: the same floats, not merely close."""
    rng = random.Random(3)
    for _ in range(2000):
        car = LongitudinalVehicle(VehicleParams(mass=rng.uniform(1, 50), drag=rng.uniform(0, 2)))
        x = tuple(rng.uniform(-1, 1) * 10.0 ** rng.randint(-3, 3) for _ in range(3))
        u, d, h = rng.uniform(-20, 20), rng.uniform(-2, 2), rng.choice((0.005, 0.01, 0.0033))
        assert rk4_step_3(car.derivative, x, u, d, h) == rk4_step(car.derivative, x, u, d, h)


def test_new_vehicle_parameters_apply_from_the_next_step():
    """The SITL sets `params` at run time: the plant's precomputed constants follow them."""
    heavy, changed = LongitudinalVehicle(VehicleParams(mass=30.0)), LongitudinalVehicle(VehicleParams())
    changed.params = VehicleParams(mass=30.0)
    for i in range(100):
        heavy.advance(2.0, i * 0.01, 0.01, NO_DISTURBANCE, 2)
        changed.advance(2.0, i * 0.01, 0.01, NO_DISTURBANCE, 2)
    assert changed.state == heavy.state


def test_rk4_with_two_substeps_matches_a_fine_reference():
    coarse, fine = Scenario2Plant(), Scenario2Plant()
    for i in range(300):
        coarse.advance(-1.5, i * 0.01, 0.01, NO_DISTURBANCE, 2)
        fine.advance(-1.5, i * 0.01, 0.01, NO_DISTURBANCE, 50)
    assert coarse.state == pytest.approx(fine.state, abs=1e-9)


def test_paper_lead_is_eq_46():
    lead = PaperLead()
    assert lead.state(10.0) == (10.0, 1.0, 0.0)
    assert lead.state(30.0) == pytest.approx((30 + 0.025 * 100, 1.5, 0.05))
    assert lead.state(50.0) == pytest.approx((50 + 0.025 * 900 - 0.025 * 100, 2.0, 0.0))


def test_lead_braking_stops_and_never_reverses():
    lead = SCENARIOS["lead-braking"].make_lead()
    speeds = [lead.state(t / 10)[1] for t in range(0, 300)]
    assert speeds[0] == pytest.approx(2.0) and speeds[-1] == 0.0 and min(speeds) >= 0.0
    assert lead.state(10.5)[2] == pytest.approx(-3.0)


def test_cut_in_halves_the_gap_at_once():
    lead = CutInLead(gap0=3.0)
    before, after = lead.state(19.999)[0] - 2.0 * 19.999, lead.state(20.0)[0] - 2.0 * 20.0
    assert before == pytest.approx(3.0) and after == pytest.approx(1.5)


def test_stop_and_go_cycles_between_rest_and_two_metres_per_second():
    lead = SCENARIOS["stop-and-go"].make_lead()
    assert lead.state(15.0)[1] == pytest.approx(2.0, abs=1e-3)
    assert lead.state(35.0)[1] == pytest.approx(0.0, abs=1e-3)


def test_table_lead_interpolates_and_coasts_after_the_end():
    lead = TableLead([0.0, 1.0], [0.0, 2.0], [2.0, 2.0], [0.0, 0.0])
    assert lead.state(0.5) == (1.0, 2.0, 0.0)
    assert lead.state(3.0) == (6.0, 2.0, 0.0)


def test_table_lead_is_the_searchsorted_interpolation_in_plain_floats():
    """state() on plain lists gives the doubles NumPy's searchsorted(side='right') and array
    arithmetic give, as Python floats: at the samples themselves (the sample at or before t),
    between them, before the first and after the last."""
    rng = np.random.default_rng(7)
    t = np.cumsum(rng.uniform(0.01, 0.5, 200))
    x, v, a = (rng.normal(size=200) * 10.0 for _ in range(3))
    lead = TableLead(t, x, v, a)
    times = [*t.tolist(), *rng.uniform(t[0] - 1.0, t[-1] + 5.0, 5000).tolist(), 0.0, -3.0]
    for ti in times:
        if ti >= t[-1]:
            expected = (float(x[-1] + v[-1] * (ti - t[-1])), float(v[-1]), 0.0)
        elif ti <= t[0]:
            expected = (float(x[0]), float(v[0]), float(a[0]))
        else:
            i = int(np.searchsorted(t, ti, side="right")) - 1
            w = (ti - t[i]) / (t[i + 1] - t[i])
            expected = tuple(float(c[i] + w * (c[i + 1] - c[i])) for c in (x, v, a))
        got = lead.state(ti)
        assert got == expected and all(type(value) is float for value in got), ti
    assert type(lead.duration) is float and lead.duration == t[-1]


def test_noise_meets_the_requested_snr():
    noise = SnrNoise(20.0, seed=1)
    signal = [math.sin(0.01 * i) for i in range(20000)]
    residual = [noise.apply("x", s) - s for s in signal]
    snr = 10 * math.log10(statistics.fmean(s * s for s in signal) / statistics.fmean(r * r for r in residual))
    assert snr == pytest.approx(20.0, abs=0.5)
    assert SnrNoise(None, seed=1).apply("x", 1.0) == 1.0


def test_overrides_are_typed_like_toml():
    assert parse_override("a.b=3") == (["a", "b"], 3)
    assert parse_override("a=[1, 2.5]") == (["a"], [1, 2.5])
    assert parse_override("kind=smlc") == (["kind"], "smlc")
    assert merge_overrides({"a": {"b": 1}}, ["a.c=true"]) == {"a": {"b": 1, "c": True}}
    with pytest.raises(ConfigError, match="a is a value"):
        merge_overrides({"a": 1}, ["a.b=2"])


def test_vehicle_params_validation_names_the_key():
    with pytest.raises(ConfigError, match=r"vehicle\.tau: must be > 0"):
        from_mapping(VehicleParams, {"tau": 0.0}, "vehicle")
    with pytest.raises(ConfigError, match=r"vehicle\.mass: expected a number, got True"):
        from_mapping(VehicleParams, {"mass": True}, "vehicle")
