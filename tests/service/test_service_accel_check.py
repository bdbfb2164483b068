"""The ego accelerometer's plausibility check, pure: times and values in, trust out."""

import math

import pytest

from smlc_rover.core.estimator import EstimatorConfig
from smlc_rover.core.types import Measurement
from smlc_rover.mavlink import EgoSample, VehicleStatus
from smlc_rover.service.accel_check import AccelCheck, AccelCheckConfig
from smlc_rover.service.config import JumpGate, load_service_config
from smlc_rover.service.vehicle_state import VehicleState
from smlc_rover.settings import ConfigError

DT = 0.01
CFG = AccelCheckConfig(threshold=0.5, time_constant=0.5, hold=2.0)


def drive(check: AccelCheck, t0: float, t1: float, speed, accel_read, v0: float = 0.0) -> list[bool]:
    """Feed speed(t) and accel_read(t, true_accel) every DT from t0 to t1; trust per sample."""
    trusted = []
    for k in range(round((t1 - t0) / DT)):
        t = t0 + k * DT
        v, a = speed(t)
        check.add_speed(t, v)
        trusted.append(check.add_accel(t, accel_read(t, a)))
    return trusted


def braking(t: float) -> tuple[float, float]:
    """2 m/s, then braking at 1.5 m/s^2 from t = 5 to a stop: (speed, true acceleration)."""
    if t < 5.0:
        return 2.0, 0.0
    v = 2.0 - 1.5 * (t - 5.0)
    return (v, -1.5) if v > 0 else (0.0, 0.0)


def honest(t: float, a: float) -> float:
    return a


def test_an_honest_accelerometer_is_trusted_through_a_hard_stop():
    check = AccelCheck(CFG)
    assert all(drive(check, 0.0, 10.0, braking, honest))
    assert check.onsets == 0


def test_an_honest_accelerometer_on_a_vehicle_already_accelerating_at_the_start_is_trusted():
    check = AccelCheck(CFG)
    assert all(drive(check, 0.0, 3.0, lambda t: (1.0 + 2.0 * t, 2.0), honest))
    assert check.onsets == 0


def test_an_accelerometer_reading_zero_while_braking_is_distrusted_within_a_quarter_second():
    check = AccelCheck(CFG)
    trusted = drive(check, 0.0, 10.0, braking, lambda t, a: 0.0)
    first = trusted.index(False) * DT
    assert 5.0 < first < 5.25  # LP(1.5) passes 0.5 after 0.5 ln(1.5) = 0.2 s
    assert check.onsets == 1 and check.disagreement > 0  # reads more than the speed's slope


def test_a_frozen_accelerometer_is_distrusted_and_trusted_again_after_agreeing_for_the_hold():
    check = AccelCheck(CFG)
    frozen = {"a": None}

    def stuck(t: float, a: float) -> float:
        if t >= 4.0:
            frozen["a"] = a if frozen["a"] is None else frozen["a"]
            return frozen["a"]
        return a

    trusted = drive(check, 0.0, 12.0, braking, stuck)
    assert not all(trusted)
    # standing still from t = 6.33 (a frozen 0 agrees with it): trusted again once the
    # disagreement has decayed within threshold / 2 and stayed there for the hold
    back = len(trusted) - trusted[::-1].index(False)
    assert 6.33 + 2.0 < back * DT < 6.33 + 2.0 + 1.5
    assert all(trusted[back:]) and check.onsets == 1
    assert check.peak > 0.5


@pytest.mark.parametrize("value", [50.0, -50.0, 99.0])
def test_a_constant_far_from_the_truth_is_distrusted_at_its_first_sample(value):
    """At 100 Hz LP moves by 2 % of a step each sample: 1 m/s^2 of a 50 m/s^2 step > 0.5."""
    check = AccelCheck(CFG)
    drive(check, 0.0, 2.0, lambda t: (2.0, 0.0), honest)
    check.add_speed(2.0, 2.0)
    assert not check.add_accel(2.0, value)
    trusted = drive(check, 2.01, 10.0, lambda t: (2.0, 0.0), lambda t, a: value)
    assert not any(trusted) and check.onsets == 1


def test_a_denormal_reads_as_zero():
    check = AccelCheck(CFG)
    trusted = drive(check, 0.0, 10.0, braking, lambda t, a: 5e-324 if t >= 4.0 else a)
    assert not all(trusted) and check.onsets == 1


def test_non_finite_samples_are_ignored_and_a_gap_restarts_the_low_passes():
    check = AccelCheck(CFG)
    drive(check, 0.0, 1.0, lambda t: (2.0, 0.0), honest)
    assert check.add_accel(1.0, math.nan) and check.add_accel(1.0, math.inf)
    check.add_speed(1.0, math.nan)
    # 2 s without speed while the vehicle accelerated: not judged as if it had not moved
    check.add_speed(3.0, 4.0)
    assert check.add_accel(3.0, 1.0)
    assert all(drive(check, 3.01, 5.0, lambda t: (4.0 + (t - 3.0), 1.0), honest))
    assert check.onsets == 0


def test_two_imu_streams_on_clocks_of_different_resolution_are_judged_together():
    """ArduPilot sends SCALED_IMU (ms) and HIGHRES_IMU (us): a stamp a fraction of a ms older
    than the last is skipped, not a restart that would keep the check blind."""
    check = AccelCheck(CFG)
    trusted = []
    for k in range(1000):
        t = k * DT
        v, a = braking(t)
        check.add_speed(t, v)
        reading = 0.0 if t >= 4.0 else a
        trusted.append(check.add_accel(t + 0.000132, reading))  # HIGHRES_IMU, then
        trusted.append(check.add_accel(math.floor(t * 1000) / 1000, reading))  # SCALED_IMU
    assert not all(trusted) and check.onsets == 1


def test_time_going_backwards_restarts_without_a_false_onset():
    check = AccelCheck(CFG)
    drive(check, 100.0, 101.0, lambda t: (2.0, 0.0), honest)
    assert all(drive(check, 0.0, 2.0, lambda t: (0.5 * t, 0.5), honest))  # the sender rebooted
    assert check.onsets == 0


def test_disabled_trusts_everything():
    check = AccelCheck(AccelCheckConfig(enabled=False))
    assert all(drive(check, 0.0, 10.0, braking, lambda t, a: 50.0))
    assert check.onsets == 0


@pytest.mark.parametrize(
    "override",
    [
        "accel_check.threshold=0",
        "accel_check.time_constant=0.001",
        "accel_check.hold=-1",
        "accel_check.threshold=nan",
    ],
)
def test_config_out_of_range_is_refused_naming_the_key(override):
    key = override.split("=")[0].split(".")[1]
    with pytest.raises(ConfigError, match=key):
        load_service_config(None, [override])


# ---- in the ego track --------------------------------------------------------------------


def vehicle(accel_check: AccelCheckConfig | None = CFG) -> VehicleState:
    vs = VehicleState(
        EstimatorConfig(),
        vehicle_system=1,
        vehicle_component=1,
        lead_from_range=False,
        state_timeout=0.2,
        ego_gate=JumpGate(2.0, 5.0),
        accel_check=accel_check,
    )
    vs.ingest(VehicleStatus(1, 1, True, 0, 4, 10, 3), 0.0)
    return vs


def run_vehicle(vs: VehicleState, t0: float, t1: float, reading) -> list[float]:
    """Brake as `braking` does, position integrated; the believed acceleration per step."""
    believed = []
    x = 0.0
    for k in range(round(t1 / DT)):
        t = k * DT
        v, a = braking(t)
        x += v * DT
        if t < t0:
            continue
        vs.ingest(EgoSample(t, Measurement(x, v), "LOCAL_POSITION_NED"), t)
        vs.ingest(EgoSample(t, Measurement(accel=reading(t, a)), "HIGHRES_IMU"), t)
        snap = vs.snapshot(t)
        assert snap.ego is not None
        believed.append(snap.ego.accel)
    return believed


def test_the_track_estimates_the_acceleration_from_position_and_speed_once_distrusted():
    vs = vehicle()
    believed = run_vehicle(vs, 0.0, 6.0, lambda t, a: 0.0 if t >= 4.0 else a)
    # distrusted at 5.2 s; after a transient the filter has the braking from position and speed
    braking_steps = believed[round(5.6 / DT) : round(6.0 / DT)]
    assert all(abs(a + 1.5) < 0.2 for a in braking_steps), braking_steps
    events = vs.take_events()
    assert [(level, counter) for level, _, counter in events] == [("warning", "accel_distrusted")]
    assert "accel_check.threshold 0.5" in events[0][1]
    assert vs.take_events() == []


def test_without_the_check_the_track_believes_the_zero():
    vs = vehicle(accel_check=None)
    believed = run_vehicle(vs, 0.0, 6.0, lambda t, a: 0.0 if t >= 4.0 else a)
    assert max(believed[round(5.4 / DT) : round(6.0 / DT)]) > -0.5  # the contrast of the test above


def test_trusted_again_is_an_info_event_without_a_counter():
    vs = vehicle()
    run_vehicle(vs, 0.0, 10.0, lambda t, a: 0.0 if t >= 4.0 else a)
    events = vs.take_events()
    assert [(level, counter) for level, _, counter in events] == [
        ("warning", "accel_distrusted"),
        ("info", None),
    ]
