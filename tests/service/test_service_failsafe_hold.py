"""failsafe.action: FAILSAFE's throttle 0 coasts; "hold" asks the autopilot to brake to a stop.

End to end in lockstep, judged by the SITL's truth: the lead brakes hard at t = 10 s while
the rover's position reads NaN for 2 s (the SITL's own fault injection), so the service
fails safe just when the lead stops in front of it.
"""

import pytest

from smlc_rover.rig.demo import demo_service_config, run_rig
from smlc_rover.settings import updated

SCENARIO, DURATION = "lead-braking", 16.0
NAN_POSITION = ["faults.nan_sensor=position", "faults.nan_windows=[[10.0, 12.0]]", "profile.kind=ideal"]


def _run(action: str):
    config = updated(demo_service_config(SCENARIO), overrides=[f'failsafe.action="{action}"'])
    run = run_rig(
        config, SCENARIO, DURATION, ["--lockstep"], sitl_set=NAN_POSITION, truth_period=config.control.period
    )
    return run, min(r.gap for r in run.truth if r.time >= 9.0)


@pytest.fixture(scope="module")
def coasting():
    return _run("coast")


def test_failsafe_coasts_into_a_braking_lead_by_default(coasting):
    """The default sends 0 and nothing else: the rover rolls into the stopped lead."""
    run, min_gap = coasting
    assert any(s["state"] == "FAILSAFE" for s in run.samples)
    assert run.service_counters.get("hold_requested", 0) == 0
    assert min_gap < 0.0  # contact (the scenario keeps 1 m at a standstill)


def test_failsafe_hold_brakes_the_rover_to_a_stop_short_of_the_lead(coasting):
    run, min_gap = _run("hold")
    _, coasting_gap = coasting
    assert run.service_counters["hold_requested"] >= 1
    assert any("asked the autopilot for HOLD" in e.get("message", "") for e in run.events)
    assert min_gap > coasting_gap + 0.3 and min_gap > 0.3
    assert run.truth[-1].ego_speed == pytest.approx(0.0, abs=0.01)  # stopped, in HOLD
    assert run.samples[-1]["state"] == "STANDBY"  # the pilot re-engages by selecting MANUAL
