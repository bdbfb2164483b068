"""VehicleState and the state rule, as pure functions of samples and injected time."""

import math

import pytest

from smlc_rover.core.estimator import EstimatorConfig
from smlc_rover.core.types import Kinematics, Measurement, StateLimits
from smlc_rover.mavlink import EgoSample, Invalid, VehicleStatus
from smlc_rover.service.config import FailsafeConfig, JumpGate
from smlc_rover.service.states import State, decide
from smlc_rover.service.vehicle_state import Snapshot, VehicleState

HOLD = 0.2
MANUAL_ARMED = VehicleStatus(1, 1, True, 0, 4, 10, 3)


def state() -> VehicleState:
    vs = VehicleState(
        EstimatorConfig(),
        vehicle_system=1,
        vehicle_component=1,
        lead_from_range=False,
        state_timeout=HOLD,
        ego_gate=JumpGate(2.0, 5.0),
    )
    vs.ingest(MANUAL_ARMED, 0.0)
    return vs


def position(t: float, x: float, v: float = 1.0) -> EgoSample:
    return EgoSample(t, Measurement(x, v), "LOCAL_POSITION_NED")


def imu(t: float, a: float = 0.0) -> EgoSample:
    return EgoSample(t, Measurement(accel=a), "HIGHRES_IMU")


def test_an_invalid_attitude_fails_safe_then_expires_without_a_restart():
    vs = state()
    vs.ingest(position(0.00, 0.0), 0.00)
    vs.ingest(Invalid("ATTITUDE", 1, "yaw is NaN"), 0.00)
    assert vs.snapshot(0.01).invalid == "yaw is NaN"
    vs.ingest(position(0.10, 0.1), 0.10)
    assert vs.snapshot(0.10).invalid == "yaw is NaN"  # within the hold
    vs.ingest(position(0.30, 0.3), 0.30)
    assert vs.snapshot(0.30).invalid is None  # no invalid ATTITUDE for longer than the hold


def test_informational_messages_never_make_the_ego_state_invalid():
    vs = state()
    vs.ingest(Invalid("VFR_HUD", 1, "groundspeed 60 beyond max_speed"), 0.0)
    vs.ingest(Invalid("GPS_GLOBAL_ORIGIN", 1, "bad origin"), 0.0)
    assert vs.snapshot(0.0).invalid is None


def test_an_imu_stamped_a_microsecond_earlier_than_the_position_is_not_time_going_backwards():
    vs = state()
    vs.ingest(position(1.000, 1.0), 0.0)
    assert not vs.snapshot(0.0).time_backwards
    vs.ingest(imu(0.999999), 0.001)  # same instant, microsecond clock, after the step
    vs.ingest(position(1.010, 1.01), 0.01)
    snap = vs.snapshot(0.01)
    assert not snap.time_backwards and snap.time == pytest.approx(1.01)


def test_a_message_whose_own_time_goes_back_restarts_the_estimate():
    vs = state()
    for k in range(5):
        vs.ingest(position(10 + 0.01 * k, 0.01 * k), 0.01 * k)
        vs.snapshot(0.01 * k)
    vs.ingest(position(0.5, 7.0, 0.0), 0.06)  # the autopilot rebooted
    snap = vs.snapshot(0.06)
    assert snap.time_backwards
    assert snap.ego.position == pytest.approx(7.0) and snap.time == pytest.approx(0.5)


def test_the_estimate_starts_only_once_position_and_speed_are_known():
    vs = state()
    vs.ingest(imu(0.00, 0.3), 0.00)
    assert vs.snapshot(0.00).ego is None
    vs.ingest(EgoSample(0.01, Measurement(position=500.0), "LOCAL_POSITION_NED"), 0.01)
    assert vs.snapshot(0.01).ego is None  # no speed yet
    vs.ingest(position(0.02, 500.02, 1.5), 0.02)
    ego = vs.snapshot(0.02).ego
    assert ego.position == pytest.approx(500.02) and ego.speed == pytest.approx(1.5)


def test_frozen_timestamps_and_imu_alone_do_not_keep_the_state_fresh():
    vs = state()
    vs.ingest(position(1.0, 1.0), 0.0)
    vs.snapshot(0.0)
    for k in range(1, 40):  # the same time_boot_ms again and again, and IMU only
        vs.ingest(position(1.0, 1.0), 0.01 * k)
        vs.ingest(imu(1.0 + 0.01 * k), 0.01 * k)
    assert vs.snapshot(0.39).ego_age == pytest.approx(0.39)


def snap(**changes) -> Snapshot:
    base = dict(
        time=1.0,
        ego=Kinematics(0.0, 1.0, 0.0),
        lead=None,
        ego_age=0.01,
        lead_age=math.inf,
        invalid=None,
        time_backwards=False,
        status=MANUAL_ARMED,
        status_age=0.1,
    )
    return Snapshot(**{**base, **changes})


@pytest.mark.parametrize(
    "changes, expected, reason",
    [
        ({}, State.ACTIVE, "fresh"),
        ({"status": None}, State.WAITING, "heartbeat"),
        ({"status_age": 5.0}, State.WAITING, "heartbeat"),
        ({"status": VehicleStatus(1, 1, False, 0, 3, 10, 3)}, State.STANDBY, "disarmed"),
        ({"status": VehicleStatus(1, 1, True, 4, 4, 10, 3)}, State.STANDBY, "HOLD"),
        (
            {"status": VehicleStatus(1, 1, True, 0, 4, 2, 3)},
            State.STANDBY,
            "QUADROTOR on MAV_AUTOPILOT_ARDUPILOTMEGA",
        ),
        (
            {"status": VehicleStatus(1, 1, True, 0, 4, 10, 12)},
            State.STANDBY,
            "GROUND_ROVER on MAV_AUTOPILOT_PX4",
        ),
        ({"status": VehicleStatus(1, 1, True, 0, 4, 11, 3)}, State.ACTIVE, "fresh"),
        ({"ego_age": 0.25}, State.FAILSAFE, "stale"),
        ({"ego": None}, State.FAILSAFE, "stale"),
        ({"ego": None, "ego_age": math.inf, "heard_for": 0.1}, State.STANDBY, "no vehicle state yet"),
        ({"ego": None, "ego_age": math.inf, "heard_for": 0.25}, State.FAILSAFE, "stale"),
        ({"invalid": "x is NaN"}, State.FAILSAFE, "x is NaN"),
        ({"time_backwards": True}, State.FAILSAFE, "backwards"),
        ({"ego": Kinematics(0.0, 3223.0, 0.0)}, State.FAILSAFE, "implausible"),
    ],
)
def test_the_state_rule(changes, expected, reason):
    decision = decide(snap(**changes), FailsafeConfig(), True, StateLimits())
    assert decision.state is expected and reason in decision.reason


def test_disabled_service_stands_by():
    assert decide(snap(), FailsafeConfig(), False, StateLimits()).state is State.STANDBY


def test_only_the_autopilot_component_heartbeat_counts():
    vs = state()
    camera = VehicleStatus(1, 100, False, 4, 3, 30, 0)  # disarmed, HOLD, on the vehicle's id
    vs.ingest(camera, 0.5)
    status = vs.snapshot(0.5).status
    assert status.armed and status.mode == 0 and status.component_id == 1


def test_a_glitch_is_rejected_and_a_stream_of_inconsistent_samples_fails_the_state():
    vs = state()
    for k in range(50):
        vs.ingest(position(0.01 * k, 1.0 + 0.01 * k), 0.01 * k)
        vs.snapshot(0.01 * k)
    vs.ingest(position(0.50, 40.0), 0.50)  # one glitch: 39 m away from the prediction
    snap = vs.snapshot(0.50)
    assert snap.invalid is None and snap.ego.position == pytest.approx(1.49, abs=0.01)
    for k in range(51, 61):  # +-10 m alternating: within the limits, but not a trajectory
        vs.ingest(position(0.01 * k, 10.0 if k % 2 else -10.0), 0.01 * k)
        snap = vs.snapshot(0.01 * k)
    assert snap.invalid is not None and "inconsistent" in snap.invalid
