"""The MAVLink endpoint's autopilot profile (sitl.profile): ArduPilot's lag, bias, noise, boot."""

from __future__ import annotations

import math

import pytest

from sitl.config import ProfileConfig, SitlConfig
from sitl.endpoint import make_lead, make_world
from sitl.mavlink_out import ekf_status_report, heartbeat
from sitl.profile import EKF_BOOTING, EKF_HEALTHY, MAV_STATE_CRITICAL, AutopilotProfile

QUIET = dict(position_noise=0.0, speed_noise=0.0, accel_noise=0.0)


def run(profile: AutopilotProfile, periods: int, throttle: float = 0.5):
    config = SitlConfig()
    world = make_world(config, 0.01, *make_lead(config))
    reported = []
    for _ in range(periods):
        sample = world.step(throttle)
        reported.append((sample, profile.observe(sample)))
    return reported


def test_the_ideal_profile_reports_the_world_as_it_measures() -> None:
    for sample, reported in run(AutopilotProfile(ProfileConfig(), seed=1), 50):
        assert reported is sample


def test_the_autopilot_profile_trails_the_truth_and_reads_its_speed_low() -> None:
    profile = AutopilotProfile(
        ProfileConfig(kind="autopilot", estimate_lag=0.06, speed_offset=-0.022, **QUIET), seed=1
    )
    history = run(profile, 200)
    for k in range(100, 200):
        sample, reported = history[k]
        then = history[k - 6][0]  # 0.06 s earlier
        assert reported.ego_measured[0] == pytest.approx(then.ego[0], abs=1e-9)
        assert reported.ego_measured[1] == pytest.approx(then.ego[1] - 0.022, abs=1e-9)
        assert reported.ego_measured[2] == pytest.approx(sample.ego[2], abs=1e-12)


def test_the_noise_is_seeded_and_of_the_configured_size() -> None:
    config = ProfileConfig(
        kind="autopilot",
        estimate_lag=0.0,
        speed_offset=0.0,
        position_noise=0.0,
        speed_noise=0.01,
        speed_noise_tau=0.01,
        accel_noise=0.0,
    )
    a = [r.ego_measured[1] - s.ego[1] for s, r in run(AutopilotProfile(config, 3), 2000)]
    b = [r.ego_measured[1] - s.ego[1] for s, r in run(AutopilotProfile(config, 3), 2000)]
    assert a == b
    assert math.sqrt(sum(x * x for x in a) / len(a)) == pytest.approx(0.01, rel=0.1)


def test_the_speed_error_wanders_slowly_as_ardupilots_does() -> None:
    """ArduPilot's speed error is correlated over seconds (measured: about 3 s), not white."""
    config = ProfileConfig(kind="autopilot", estimate_lag=0.0, speed_offset=0.0, position_noise=0.0)
    errors = [r.ego_measured[1] - s.ego[1] for s, r in run(AutopilotProfile(config, 5), 1000)]
    steps = [b - a for a, b in zip(errors, errors[1:])]
    step_rms = math.sqrt(sum(d * d for d in steps) / len(steps))
    expected = config.speed_noise * math.sqrt(2 * 0.01 / config.speed_noise_tau)  # GM increment
    assert step_rms == pytest.approx(expected, rel=0.15)


def test_the_boot_phase_is_critical_without_a_position_solution() -> None:
    profile = AutopilotProfile(ProfileConfig(kind="autopilot", boot_s=20.0), seed=1)
    assert profile.health(5.0) == (EKF_BOOTING, MAV_STATE_CRITICAL)
    assert profile.health(20.0) == (EKF_HEALTHY, None)
    assert AutopilotProfile(ProfileConfig(boot_s=20.0), 1).health(0.0) == (EKF_HEALTHY, None)


def test_heartbeat_and_ekf_report_carry_the_profile(start_sitl) -> None:
    running = start_sitl('profile.kind="autopilot"', "profile.boot_s=100")
    view = running.endpoint.view()
    assert heartbeat(view).system_status == MAV_STATE_CRITICAL
    assert ekf_status_report(view).flags == EKF_BOOTING


def test_the_autopilot_skips_periods_at_the_configured_rate_and_the_ideal_one_never() -> None:
    """ArduPilot's positions came 10, 20 or 30 ms apart: some 100 Hz slots carry nothing."""
    times = [k * 0.01 for k in range(4000)]
    profile = AutopilotProfile(ProfileConfig(kind="autopilot", period_skip=0.2), 7)
    asked_twice = [(profile.skips_period(t), profile.skips_period(t)) for t in times]
    assert all(a == b for a, b in asked_twice)  # drawn once per period
    skips = [a for a, _ in asked_twice]
    again = AutopilotProfile(ProfileConfig(kind="autopilot", period_skip=0.2), 7)
    assert skips == [again.skips_period(t) for t in times]  # seeded
    assert sum(skips) / len(skips) == pytest.approx(0.2, abs=0.03)
    assert not any(AutopilotProfile(ProfileConfig(period_skip=0.5), 7).skips_period(t) for t in times)
