"""The ACC regimes: the more cautious command wins, switches are bumpless, the slew is bounded."""

import pytest

from smlc_rover.core.acc import AdaptiveCruise, CruiseConfig
from smlc_rover.core.presets import headway_controller
from smlc_rover.core.spacing import SpacingPolicy
from smlc_rover.core.types import Kinematics

U_MAX, DT = 18.0, 0.01


def acc(slew_rate: float = 0.0, **cruise) -> AdaptiveCruise:
    return AdaptiveCruise(
        headway_controller(), CruiseConfig(**cruise), SpacingPolicy(1.0, 1.0), U_MAX, slew_rate
    )


def test_without_a_lead_cruise_drives_toward_the_set_speed():
    a = acc(set_speed=2.0)
    step = a.step(Kinematics(0.0, 1.0, 0.0), None, DT)
    assert step.regime == "cruise" and step.throttle > 0
    assert step.errors == (1.0, -0.0, -0.0)


def test_a_close_lead_makes_follow_win_because_it_asks_for_less():
    a = acc(set_speed=2.0)
    ego = Kinematics(0.0, 1.0, 0.0)
    near = Kinematics(1.5, 1.0, 0.0)  # desired gap 2 m, only 1.5 m: follow wants to slow down
    step = a.step(ego, near, DT)
    assert step.regime == "follow" and step.output.u < 0


def test_a_far_lead_leaves_cruise_in_charge():
    a = acc(set_speed=2.0)
    ego = Kinematics(0.0, 1.0, 0.0)
    far = Kinematics(20.0, 1.0, 0.0)  # follow would accelerate hard to close the gap
    assert a.step(ego, far, DT).regime == "cruise"
    beyond = Kinematics(50.0, 1.0, 0.0)  # beyond follow_range: not a lead at all
    assert a.step(ego, beyond, DT).regime == "cruise"


def test_a_switch_of_regime_does_not_jump_the_throttle():
    a = acc(set_speed=2.0)
    ego = Kinematics(0.0, 1.0, 0.0)
    throttles = [a.step(ego, None, DT).throttle for _ in range(200)]
    switched = a.step(ego, Kinematics(1.9, 1.0, 0.0), DT)  # a lead appears slightly close
    assert switched.regime == "follow"
    k = a.controllers["follow"].state.k
    assert abs(switched.throttle - throttles[-1]) <= (k + 1e-9) / U_MAX  # only its u_c differs


def test_only_the_regime_in_charge_learns():
    a = acc(set_speed=2.0)
    before = a.controllers["follow"].state_dict()
    for _ in range(50):
        a.step(Kinematics(0.0, 1.0, 0.0), None, DT)
    after = a.controllers["follow"].state_dict()
    assert after["steps"] == before["steps"] and after["k"] == before["k"]
    assert a.controllers["cruise"].state_dict()["steps"] == 50


def test_the_throttle_never_changes_faster_than_the_slew_rate():
    a = acc(slew_rate=2.0, set_speed=3.0)
    ego = Kinematics(0.0, 0.0, 0.0)
    previous = 0.0
    for _ in range(100):
        throttle = a.step(ego, Kinematics(2.0, 0.0, 0.0) if _ > 50 else None, DT).throttle
        assert abs(throttle - previous) <= 2.0 * DT + 1e-12
        previous = throttle


def test_paper_mode_cruise_only_without_a_lead():
    a = acc(set_speed=0.5, cap_follow=False)
    ego = Kinematics(0.0, 1.0, 0.0)
    assert a.step(ego, Kinematics(20.0, 1.0, 0.0), DT).regime == "follow"
    assert a.step(ego, None, DT).regime == "cruise"


def test_bad_slew_rate_names_the_key():
    with pytest.raises(ValueError, match="slew_rate"):
        acc(slew_rate=-1.0)
