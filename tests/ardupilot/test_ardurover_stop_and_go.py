"""stop-and-go under the real ArduPilot Rover SITL with MAVProxy between it and the service.

MAVProxy is the master on ArduPilot's SERIAL0 and forwards to the service (the
sim_vehicle.py layout); as a ground station it re-sends REQUEST_DATA_STREAM every 15 s,
which overwrites the service's rates: the service must notice and ask again.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest
from rig import Rig, needs_ardurover, run_to_the_end, start_rig
from truth_metrics import RunFigures, figures

_BESIDE = Path(sys.executable).with_name("mavproxy.py")
HAVE_MAVPROXY = shutil.which("mavproxy.py") is not None or _BESIDE.exists()
pytestmark = [
    needs_ardurover,
    pytest.mark.skipif(not HAVE_MAVPROXY, reason="MAVProxy (the gcs extra) missing"),
]

DURATION = 50.0  # one stop-and-go cycle (40 s) and the next start
SINCE = 10.0  # s of scenario time: after the start from rest


SERVICE_SETTINGS = (
    "--set", "spacing.headway=1.0", "--set", "spacing.standstill=1.0",
    "--set", "failsafe.min_gap=0.0", "--set", "cruise.cap_follow=true",
    "--set", "cruise.set_speed=2.5",  # above the lead's 2 m/s: a rover behind can close up
    "--set", "controller.smlc.order=2", "--set", "controller.smlc.alpha0=10.0",
    # Against ArduPilot's noise (docs/ardupilot.md, "stop-and-go"): the switching gain at
    # the paper's k(0) = 1, not the ideal demo's 5 (k sgn(s) turned its noise into
    # chatter), and a lead position trusted to 5 cm (ArduPilot forwards the lead's
    # messages with jitter: it moved 0 or 4-8 cm in some 10 ms steps instead of 2).
    "--set", "controller.smlc.k0=1.0", "--set", "estimator.lead.position_std=0.05",
)  # fmt: skip
"""The service's settings on top of config/rover-ardupilot.toml (the profile's test too)."""


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> tuple[Rig, RunFigures]:
    """One stop-and-go run (headway 1 s, standstill 1 m) with MAVProxy attached."""
    rig = Rig("stop-and-go", workdir=tmp_path_factory.mktemp("stop-and-go"))
    start_rig(rig, duration=DURATION, mavproxy=True, service_args=SERVICE_SETTINGS)
    run_to_the_end(rig, DURATION, timeout=200)
    figs = figures(rig.rec, headway=1.0, standstill=1.0, since=SINCE)
    print(f"stop-and-go under ardurover + MAVProxy: {figs.line()}")
    return rig, figs


def test_the_service_stays_active_with_mavproxy_attached(run) -> None:
    rig, figs = run
    transitions = [
        (e["from_state"], e["to_state"], e["reason"]) for e in rig.rec.events if e.get("kind") == "transition"
    ]
    first = next(i for i, tr in enumerate(transitions) if tr[1] == "ACTIVE")
    left = [tr for tr in transitions[first + 1 :] if tr[2] != "service stopping"]
    assert not left, f"left ACTIVE: {left}"
    assert figs.active_samples > 2500  # 40 s at 100 Hz less the slots ArduPilot skips: 3166-3885 seen


def test_no_collision_and_the_belief_near_the_truth(run) -> None:
    """No collision, and the service's belief near the truth (measured 0.017-0.018 m rms:
    ArduPilot's position drifts about 3 cm from the truth while the rover stands)."""
    _, figs = run
    assert figs.min_gap > 0.0, figs.line()
    assert figs.belief_vs_truth_rms <= 0.05, figs.line()


def test_stop_and_go_meets_issue_10(run) -> None:
    """The goal: true rms <= 0.05 m and no chatter, mean |dthrottle| <= 0.005 per step
    (measured in four runs: 0.0208-0.0228 m, 0.0014-0.0022; docs/ardupilot.md)."""
    _, figs = run
    assert figs.true_rms <= 0.05, figs.line()
    assert figs.mean_abs_dthrottle <= 0.005, figs.line()
