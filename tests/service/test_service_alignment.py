"""Ego and lead estimates predicted to the control instant (service.alignment), pure."""

import pytest

from smlc_rover.core.types import Kinematics
from smlc_rover.service.alignment import ClockOffset, aligned, predict


def test_the_offset_is_the_fastest_sample_of_the_window() -> None:
    clock = ClockOffset(window=1.0)
    for k, delay in enumerate([0.004, 0.001, 0.006, 0.002]):
        clock.add(100.0 + 0.01 * k + delay, 0.01 * k)
    assert clock.value == pytest.approx(100.001)
    clock.add(102.0 + 0.003, 2.0)  # the fast one left the window
    assert clock.value == pytest.approx(100.003)


def test_prediction_follows_constant_jerk() -> None:
    k = Kinematics(1.0, 2.0, 0.5, 0.3)
    p = predict(k, 0.1)
    assert p.position == pytest.approx(1.0 + 0.2 + 0.5 * 0.01 / 2 + 0.3 * 0.001 / 6)
    assert p.speed == pytest.approx(2.0 + 0.05 + 0.3 * 0.01 / 2)
    assert p.accel == pytest.approx(0.5 + 0.03)


def test_two_clocks_meet_at_the_same_instant() -> None:
    """Ego stamped on its boot clock, lead on another: both are brought to `now`."""
    ego, lead = Kinematics(10.0, 2.0, 0.0), Kinematics(12.0, 2.0, 0.0)
    now = 500.0
    ego_at = aligned(ego, 20.0, offset=479.99, now=now, delay=0.0, max_horizon=0.2)
    lead_at = aligned(lead, 7.95, offset=492.0, now=now, delay=0.0, max_horizon=0.2)
    assert ego_at.position == pytest.approx(10.02) and lead_at.position == pytest.approx(12.1)
    assert aligned(ego, 20.0, 479.0, now, 0.0, 0.2).position == pytest.approx(10.4)  # capped
    assert aligned(ego, 20.0, None, now, 0.0, 0.2) is ego
