"""Our SITL with its autopilot profile against the same service config as ArduPilot.

It runs without the firmware: CI without ARDUROVER still drives the service on estimates
that trail, read low and wander as ArduPilot's do (sitl.profile, docs/ardupilot.md).
"""

from __future__ import annotations

import pytest
from rig import ROOT, Rig, run_to_the_end, start_sitl_rig
from truth_metrics import RunFigures, figures

DURATION = 45.0
SINCE = 20.0


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> RunFigures:
    """paper-acc in real time with the autopilot profile; the ArduPilot service config."""
    rig = Rig("paper-acc", workdir=tmp_path_factory.mktemp("profile"))
    start_sitl_rig(rig, DURATION, ("--set", 'profile.kind="autopilot"'))
    run_to_the_end(rig, DURATION, timeout=120)
    figs = figures(rig.rec, headway=0.0, standstill=0.0, since=SINCE)
    print(f"paper-acc, our SITL with the autopilot profile: {figs.line()}")
    return figs


ARDUROVER_TRUE_RMS = (0.0104, 0.0126)
"""True rms spacing error of paper-acc under ardurover with the same service config, t >= 20 s
(five runs, docs/ardupilot.md)."""


def test_the_profile_gives_ardurovers_true_error_within_a_factor_of_two(run) -> None:
    """The issue's criterion: CI without the firmware sees what the firmware would."""
    # 25 s at 100 Hz, less the periods the profile skips (15 %): measured 2142 and 1970
    assert run.active_samples > 1750
    low, high = ARDUROVER_TRUE_RMS
    assert low / 2 <= run.true_rms <= 2 * high, run.line()


def test_the_service_believes_nearly_what_the_truth_shows(run) -> None:
    assert run.belief_vs_truth_rms <= 0.02, run.line()  # measured 0.0050 (ardurover 0.0045-0.006)


ARDUROVER_STOP_AND_GO_TRUE_RMS = (0.0208, 0.0228)
"""True rms spacing error of stop-and-go under ardurover with MAVProxy and the same service
settings, t >= 10 s (four runs, docs/ardupilot.md)."""


def test_on_stop_and_go_the_profile_gives_ardurovers_true_error_within_a_factor_of_two() -> None:
    """stop-and-go in lockstep on the profile (deterministic, no firmware), the settings of
    test_ardurover_stop_and_go.py, judged by the SITL's truth."""
    import numpy as np
    from test_ardurover_stop_and_go import SERVICE_SETTINGS

    from smlc_rover.rig.demo import run_rig
    from smlc_rover.service.config import load_service_config

    overrides = [item for item in SERVICE_SETTINGS if item != "--set"]
    config = load_service_config(
        ROOT / "config" / "rover-ardupilot.toml",
        [*overrides, 'control.trigger="lockstep"', 'telemetry.vehicle_id="profile"'],
    )
    sitl = ["--lockstep", "--set", 'profile.kind="autopilot"', "--seed", "1"]
    run = run_rig(config, "stop-and-go", 50.0, sitl, truth_period=config.control.period)
    t = np.array([r.time for r in run.truth])
    e = np.array([r.gap - 1.0 - 1.0 * r.ego_speed for r in run.truth])[t >= 10.0]
    true_rms = float(np.sqrt(np.mean(e * e)))
    low, high = ARDUROVER_STOP_AND_GO_TRUE_RMS
    assert low / 2 <= true_rms <= 2 * high, true_rms  # measured 0.0187 (seeds 2, 3: 0.0181, 0.0200)
