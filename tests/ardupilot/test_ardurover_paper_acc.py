"""paper-acc under the real ArduPilot Rover SITL, judged by the truth; then the service is killed."""

from __future__ import annotations

import time

import pytest
from rig import EKF_HEALTHY, Rig, needs_ardurover, start_rig, stop_rig
from truth_metrics import RunFigures, figures, first_healthy_wall

pytestmark = needs_ardurover

DURATION = 60.0
KILL_AT = 60.5
RC_OVERRIDE_TIME = 0.5  # config/ardupilot-rover.parm
HEALTHY_STATES = (3, 4)  # MAV_STATE_STANDBY, MAV_STATE_ACTIVE


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> tuple[Rig, RunFigures, float | None]:
    """One paper-acc run; the service is SIGKILLed at KILL_AT s of scenario time."""
    rig = Rig("paper-acc", workdir=tmp_path_factory.mktemp("paper-acc"))
    start_rig(rig, duration=KILL_AT + 3.0)
    try:
        assert rig.wait(lambda: rig.truth_time() >= KILL_AT, timeout=200), (
            f"scenario at {rig.truth_time()} s; service log:\n{rig.log('service')[-3000:]}"
        )
        killed = time.time()
        rig.kill("service")
        assert rig.wait(lambda: rig.truth_time() >= KILL_AT + 2.5, timeout=30)
        after = [r for r in rig.rec.truth if r["wall_time"] >= killed]
        last_driven = max((r["wall_time"] for r in after if r["throttle"] != 0.0), default=killed)
        neutral_after = last_driven - killed
    finally:
        stop_rig(rig)
    figs = figures(rig.rec, headway=0.0, standstill=0.0, since=20.0)
    print(f"paper-acc under ardurover: {figs.line()}, neutral {neutral_after:.3f} s after kill")
    return rig, figs, neutral_after


def test_no_active_step_before_the_ekf_is_healthy(run) -> None:
    rig, figs, _ = run
    healthy = first_healthy_wall(rig.rec, EKF_HEALTHY, HEALTHY_STATES)
    assert healthy is not None and figs.first_active_wall is not None
    assert figs.first_active_wall >= healthy - 0.05, (
        f"ACTIVE {healthy - figs.first_active_wall:.2f} s before the EKF was healthy"
    )
    driven = [r["wall_time"] for r in rig.rec.truth if r["throttle"] != 0.0]
    assert driven and min(driven) >= healthy


def test_killing_the_service_returns_the_throttle_to_neutral(run) -> None:
    _, _, neutral_after = run
    assert neutral_after <= RC_OVERRIDE_TIME + 0.2, f"throttle held {neutral_after:.3f} s"


def test_the_service_believes_what_the_truth_shows(run) -> None:
    """Issue 10: believed spacing error within 0.01 m (rms) of the true one (was 0.09-0.11 m)."""
    _, figs, _ = run
    assert figs.active_samples > 2500  # 40 s at 100 Hz less the slots ArduPilot skips: 3166-3885 seen
    assert figs.belief_vs_truth_rms <= 0.01, figs.line()


def test_the_spacing_meets_issue_10(run) -> None:
    """The goal: true rms <= 0.02 m from t = 20 s, u_c share <= 0.15 (measured with this config
    in five runs on a loaded machine: 0.0104-0.0126 m, 0.111-0.129; docs/ardupilot.md)."""
    _, figs, _ = run
    assert figs.true_rms <= 0.02, figs.line()
    assert figs.uc_share <= 0.15, figs.line()
