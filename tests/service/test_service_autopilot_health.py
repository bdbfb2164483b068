"""The autopilot-health gate and the rate watch (service.autopilot_health), pure."""

from smlc_rover.mavlink import VehicleStatus
from smlc_rover.service.autopilot_health import (
    EKF_ATTITUDE,
    EKF_POS_HORIZ_ABS,
    AutopilotConfig,
    EkfReport,
    RateWatch,
    estimate_problem,
)

FLAGS = EKF_ATTITUDE | EKF_POS_HORIZ_ABS
GATED = AutopilotConfig(ekf_flags=FLAGS, ekf_timeout=1.0)


def status(system_status: int) -> VehicleStatus:
    return VehicleStatus(1, 1, True, 0, system_status, 10, 3)


def test_a_critical_heartbeat_is_unhealthy_whatever_the_ekf_says() -> None:
    problem = estimate_problem(GATED, status(5), EkfReport(FLAGS, 0.0), 0.1)
    assert problem == "autopilot system status 5 (MAV_STATE)"
    assert estimate_problem(AutopilotConfig(), status(4), None, 0.0) is None


def test_the_ekf_needs_every_required_flag_and_a_recent_report() -> None:
    assert estimate_problem(GATED, status(4), None, 0.0) == "no recent EKF_STATUS_REPORT"
    assert estimate_problem(GATED, status(4), EkfReport(EKF_ATTITUDE, 0.0), 0.5) == "EKF flags 0x1 lack 0x10"
    assert estimate_problem(GATED, status(4), EkfReport(FLAGS | 0x4, 0.0), 0.5) is None
    assert estimate_problem(GATED, status(4), EkfReport(FLAGS, 0.0), 1.5) == "no recent EKF_STATUS_REPORT"


def test_the_rate_watch_asks_again_once_the_stream_goes_quiet() -> None:
    watch = RateWatch(AutopilotConfig(rate_watch_periods=3.0, rerequest_hold=1.0), 0.01)
    assert not watch.due(10.0)  # never streamed (e.g. before ArduPilot's EKF): no spam
    watch.position(10.0)
    assert not watch.due(10.03)
    assert watch.due(10.031)
    watch.requested(10.031)
    assert not watch.due(10.5) and watch.due(11.04)


def test_an_unhealthy_estimate_fails_safe_even_when_fresh() -> None:
    from smlc_rover.core.types import Kinematics, StateLimits
    from smlc_rover.service.config import FailsafeConfig
    from smlc_rover.service.states import State, decide
    from smlc_rover.service.vehicle_state import Snapshot

    snap = Snapshot(
        1.0,
        Kinematics(0.0, 0.0, 0.0),
        None,
        0.0,
        0.0,
        None,
        False,
        status(4),
        0.0,
        estimate_problem="EKF flags 0x1 lack 0x10",
    )
    decision = decide(snap, FailsafeConfig(), True, StateLimits())
    assert decision.state is State.FAILSAFE and "0x10" in decision.reason
