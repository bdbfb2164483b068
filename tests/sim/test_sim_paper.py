"""The paper's claims and the issue's figures, from the offline closed loop."""

import math

import numpy as np
import pytest

from smlc_rover.sim.closed_loop import simulate
from smlc_rover.sim.config import build_run_config
from smlc_rover.sim.metrics import compute_metrics


def run(scenario: str, *overrides: str) -> tuple[dict, dict]:
    config = build_run_config(scenario, list(overrides))
    record = simulate(config)
    return compute_metrics(record.columns, config.duration, record.wall_s), record.columns


@pytest.fixture(scope="module")
def paper_acc():
    return run("paper-acc")


def test_paper_acc_error_vanishes_and_the_network_takes_over(paper_acc):
    metrics, cols = paper_acc
    assert metrics["rms_error_late"] <= 0.01
    assert metrics["uc_share_late"] <= 0.10
    for name, values in cols.items():
        assert np.all(np.isfinite(values)), f"column {name} has NaN or inf"


def test_paper_acc_gain_and_learning_rate_settle(paper_acc):
    metrics, _ = paper_acc
    assert 0 <= metrics["k_growth_last_10s"] < 0.01
    assert 0 <= metrics["alpha_growth_last_10s"] < 0.01
    assert 0.0 <= metrics["q_final"] <= 1.0


def test_paper_noise_regulates_within_two_centimetres():
    metrics, cols = run("paper-noise")
    assert metrics["rms_error_late"] <= 0.02
    assert np.all(np.isfinite(cols["u"]))


@pytest.mark.parametrize("scenario", ["stop-and-go", "lead-braking", "cut-in"])
def test_realistic_scenarios_never_collide(scenario):
    metrics, _ = run(scenario)
    assert not metrics["collided"]
    assert metrics["min_gap_m"] > 0.0


@pytest.mark.parametrize("override", ["vehicle.mass=18", "vehicle.tau=0.3"])
def test_paper_acc_with_a_heavier_or_slower_vehicle(override):
    metrics, _ = run("paper-acc", override)
    assert metrics["rms_error_late"] <= 0.05


def test_the_paper_literal_consequent_law_is_one_setting_away():
    """consequent_gain = 1 is eq. 21 as printed: still converges, with a larger u_c share."""
    metrics, _ = run("paper-acc", "controller.smlc.consequent_gain=1.0")
    assert metrics["rms_error_late"] <= 0.01
    assert metrics["uc_share_late"] > 0.10


def test_the_plant_drives_with_vehicle_u_max_and_the_controller_believes_actuator_u_max():
    """Throttle is u / actuator.u_max, the plant's force throttle * vehicle.u_max: a drive
    twice as strong as the controller believes moves the rover differently, a matching one
    of half the force exactly as the nominal one (no saturation in these 3 s)."""
    nominal = run("lead-braking", "duration=3")[1]
    mismatched = run("lead-braking", "duration=3", "actuator.u_max=9")[1]
    matched = run("lead-braking", "duration=3", "actuator.u_max=9", "vehicle.u_max=9")[1]
    assert mismatched["throttle"][1] == pytest.approx(2 * nominal["throttle"][1])
    assert not np.allclose(mismatched["ego_v"], nominal["ego_v"], rtol=0, atol=1e-9)
    assert np.allclose(matched["ego_v"], nominal["ego_v"], rtol=0, atol=1e-9)
    assert not np.any(nominal["saturated"])


def test_same_seed_same_run_and_other_seed_other_noise():
    a = run("paper-noise", "seed=3")[1]["e"]
    b = run("paper-noise", "seed=3")[1]["e"]
    c = run("paper-noise", "seed=4")[1]["e"]
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_metrics_definitions_on_a_known_record():
    t = np.arange(0.0, 3.0, 0.5)
    ones = np.ones_like(t)
    cols = {
        "t": t,
        "e_true": np.array([3.0, -3.0, 1.0, -1.0, 2.0, -2.0]),
        "u_c": 0.5 * ones,
        "u_n": 1.5 * ones,
        "u": 2.0 * ones,
        "gap": np.array([0.0, 1.0, -0.5, 2.0, 2.0, 2.0]),
        "k": np.array([1.0, 1.0, 1.0, 1.0, 1.0, 1.01]),
        "alpha": ones,
        "q": 0.5 * ones,
        "saturated": np.array([1.0, 0, 0, 0, 0, 0]),
        "ego_jerk": np.array([0, 4.0, 0, 0, 0, 0]),
    }
    m = compute_metrics(cols, 3.0, 0.5)
    assert m["rms_error_late"] == pytest.approx(math.sqrt((1 + 1 + 4 + 4) / 4))
    assert m["max_abs_error_late"] == 2.0
    assert m["uc_share_late"] == pytest.approx(0.25)
    assert m["collided"] and m["min_gap_m"] == -0.5
    assert m["control_effort"] == 4.0 and m["max_abs_jerk"] == 4.0
    assert m["saturated_fraction"] == pytest.approx(1 / 6)
    assert m["realtime_factor"] == 6.0 and m["steps"] == 6


class _Recording:
    """A controller that records what it is given and what it answers (for the column test)."""

    def __init__(self, inner):
        self.inner, self.u_max, self.calls = inner, inner.u_max, []

    def step(self, derivatives, dt, learn=True):
        out = self.inner.step(derivatives, dt, learn)
        self.calls.append((tuple(derivatives), out))
        return out


@pytest.mark.parametrize("kind", ["smlc", "pid"])
def test_every_column_is_what_the_controller_was_given_and_answered(kind):
    """The row of a step is assembled in RECORDED's order and renamed to COLUMNS: each
    column holds its own quantity (None as NaN, saturated as 0/1), bit for bit, whichever
    controller ran (PID reports no k, alpha or q). A weak drive saturates now and then."""
    from smlc_rover.core.controller import make_controller

    weak = ["actuator.u_max=4", "vehicle.u_max=4"]
    config = build_run_config("paper-acc", ["duration=20", f"controller.kind={kind}", *weak])
    recorder = _Recording(make_controller(config.controller, config.actuator.u_max))
    cols = simulate(config, controller=recorder).columns
    errors = np.array([d[:3] for d, _ in recorder.calls])
    for j, name in enumerate(("e", "e_dot", "e_ddot")):
        assert np.array_equal(cols[name], errors[:, j])
    for name in ("s", "u", "u_c", "u_n", "throttle", "k", "alpha", "q", "saturated"):
        values = [getattr(out, name) for _, out in recorder.calls]
        expected = [math.nan if value is None else float(value) for value in values]
        assert np.array_equal(cols[name], np.array(expected), equal_nan=True), name
    assert np.any(cols["saturated"] == 1.0) and np.any(cols["saturated"] == 0.0)
    assert np.array_equal(cols["gap"], cols["lead_x"] - cols["ego_x"])
