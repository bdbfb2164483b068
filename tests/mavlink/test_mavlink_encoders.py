"""Throttle encoders (MANUAL_CONTROL z, RC PWM, override channels) and the rate-request queue."""

from __future__ import annotations

import math

import pytest

from smlc_rover.mavlink.encoders import (
    UINT16_MAX,
    interval_us,
    manual_control_z,
    rc_override_channels,
    rc_pwm,
)
from smlc_rover.mavlink.intervals import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_IN_PROGRESS,
    IntervalRequests,
)


@pytest.mark.parametrize(
    ("throttle", "z"),
    [
        (0.0, 0),
        (0.5, 500),
        (1.0, 1000),
        (-0.25, -250),
        (0.0006, 1),
        (0.0004, 0),
        (1.7, 1000),
        (-2.0, -1000),
        (math.nan, 0),
        (math.inf, 0),
        (-math.inf, 0),
    ],
)
def test_manual_control_z_rounds_and_clips(throttle: float, z: int) -> None:
    assert manual_control_z(throttle) == z


@pytest.mark.parametrize(
    ("throttle", "pwm"),
    [
        (0.0, 1500),
        (1.0, 2000),
        (-1.0, 1000),
        (0.25, 1625),
        (-0.5, 1250),
        (3.0, 2000),
        (math.nan, 1500),
    ],
)
def test_rc_pwm_is_1500_plus_500_throttle_by_default(throttle: float, pwm: int) -> None:
    assert rc_pwm(throttle, 1000, 1500, 2000) == pwm


def test_rc_pwm_is_linear_on_each_side_of_an_off_centre_trim() -> None:
    assert rc_pwm(1.0, 1100, 1400, 1900) == 1900
    assert rc_pwm(0.5, 1100, 1400, 1900) == 1650
    assert rc_pwm(-0.5, 1100, 1400, 1900) == 1250
    assert rc_pwm(-1.0, 1100, 1400, 1900) == 1100


def test_override_channels_touch_only_the_throttle_channel() -> None:
    values = rc_override_channels(3, 1600)
    assert len(values) == 18
    assert values[2] == 1600
    assert values[:2] + values[3:8] == [UINT16_MAX] * 7  # 1..8: UINT16_MAX = ignore
    assert values[8:] == [0] * 10  # 9..18: 0 = ignore


def test_release_values_follow_the_spec_per_channel_group() -> None:
    assert rc_override_channels(3, None)[2] == 0  # 1..8: 0 = release
    assert rc_override_channels(10, None)[9] == UINT16_MAX - 1  # 9..18: UINT16_MAX-1 = release
    with pytest.raises(ValueError, match="rc_throttle_channel 19"):
        rc_override_channels(19, 1500)


def test_interval_us_from_rate() -> None:
    assert interval_us(30, 50.0) == 20_000
    assert interval_us(30, 0.2) == 5_000_000
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="message 30"):
            interval_us(30, bad)


def test_interval_requests_one_in_flight_until_acked() -> None:
    queue = IntervalRequests(command_timeout=0.5, command_retries=2)
    queue.add({30: 50.0, 32: 25.0})
    given_up, attempt = queue.tick(0.0)
    assert given_up is None and attempt is not None
    assert (attempt.message_id, attempt.interval_us, attempt.confirmation) == (30, 20_000, 0)
    assert queue.tick(0.1) == (None, None)  # waiting for the ack, second not sent yet
    result = queue.acknowledge(MAV_RESULT_ACCEPTED, 0.2)
    assert result is not None and result.accepted and result.message_id == 30
    assert result.rate_hz == 50.0 and result.attempts == 1
    _, attempt = queue.tick(0.2)
    assert attempt is not None and attempt.message_id == 32 and attempt.interval_us == 40_000
    assert len(queue) == 1


def test_interval_requests_resend_then_give_up() -> None:
    queue = IntervalRequests(command_timeout=0.5, command_retries=2)
    queue.add({26: 50.0})
    confirmations = []
    for now in (0.0, 0.6, 1.2):
        given_up, attempt = queue.tick(now)
        assert given_up is None and attempt is not None
        confirmations.append(attempt.confirmation)
    assert confirmations == [0, 1, 2]
    given_up, attempt = queue.tick(1.8)
    assert attempt is None and given_up is not None
    assert given_up.result is None and given_up.attempts == 3 and not given_up.accepted
    assert len(queue) == 0


def test_interval_requests_in_progress_and_stray_acks() -> None:
    queue = IntervalRequests(command_timeout=0.5, command_retries=0)
    assert queue.acknowledge(MAV_RESULT_ACCEPTED, 0.0) is None  # nothing in flight
    queue.add({74: 4.0})
    queue.tick(0.0)
    assert queue.acknowledge(MAV_RESULT_IN_PROGRESS, 0.4) is None
    assert queue.tick(0.6) == (None, None)  # deadline moved to 0.9
    result = queue.acknowledge(4, 0.7)  # MAV_RESULT_FAILED
    assert result is not None and result.result == 4 and not result.accepted


def test_interval_requests_newer_rate_replaces_a_queued_one() -> None:
    queue = IntervalRequests(command_timeout=0.5, command_retries=0)
    queue.add({30: 10.0, 32: 10.0})
    queue.tick(0.0)  # 30 in flight
    queue.add({30: 50.0, 32: 20.0})
    assert len(queue) == 3  # 30 in flight, then 30 @ 50 Hz and 32 @ 20 Hz
    queue.acknowledge(MAV_RESULT_ACCEPTED, 0.1)
    _, attempt = queue.tick(0.1)
    assert attempt is not None and (attempt.message_id, attempt.interval_us) == (30, 20_000)
