"""Our SITL with its autopilot profile against the same service config as ArduPilot.

It runs without the firmware: CI without ARDUROVER still drives the service on estimates
that trail, read low and wander as ArduPilot's do (sitl.profile, docs/ardupilot.md).
"""

from __future__ import annotations

import pytest
from rig import Rig, run_to_the_end, start_sitl_rig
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


ARDUROVER_TRUE_RMS = (0.0153, 0.0645)
"""True rms spacing error of paper-acc under ardurover with the same service config, t >= 20 s
(two runs, docs/ardupilot.md)."""


def test_the_profile_gives_ardurovers_true_error_within_a_factor_of_two(run) -> None:
    """The issue's criterion: CI without the firmware sees what the firmware would."""
    assert run.active_samples > 2000
    low, high = ARDUROVER_TRUE_RMS
    assert low / 2 <= run.true_rms <= 2 * high, run.line()


def test_the_service_believes_nearly_what_the_truth_shows(run) -> None:
    assert run.belief_vs_truth_rms <= 0.03, run.line()  # measured 0.013 (ardurover 0.006)
