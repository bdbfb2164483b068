"""End to end: `smlc-rover demo` runs the SITL in lockstep, the service and a telemetry subscriber."""

import json
import subprocess
import sys

import pytest

from smlc_rover.rig.demo import demo_service_config, run_demo, run_rig
from smlc_rover.sim.closed_loop import simulate
from smlc_rover.sim.config import build_run_config
from smlc_rover.sim.metrics import compute_metrics


def test_demo_paper_acc_matches_simulate_and_the_paper_figures(tmp_path):
    """The ideal profile is the paper's reproduction: the demo's figures are simulate's."""
    png = tmp_path / "demo.png"
    proc = subprocess.run(
        [sys.executable, "-m", "smlc_rover.cli", "demo", "--profile", "ideal", "--json", "--plot", str(png)],
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert proc.returncode == 0, proc.stderr
    demo = json.loads(proc.stdout)
    config = build_run_config("paper-acc", [])
    record = simulate(config)
    offline = compute_metrics(record.columns, config.duration, record.wall_s)
    assert demo["samples_active"] == 6001 and demo["simulated_s"] == 60.0  # every period from t=0
    tolerance = max(0.1 * offline["rms_error_late"], 0.002)
    assert abs(demo["rms_error_late"] - offline["rms_error_late"]) <= tolerance
    assert abs(demo["uc_share_late"] - offline["uc_share_late"]) <= 0.05
    assert demo["rms_error_late"] <= 0.01 and demo["uc_share_late"] <= 0.10
    assert demo["true_rms_error_late"] == pytest.approx(demo["rms_error_late"], rel=0.01)
    assert demo["belief_vs_truth_rms_late"] <= 1e-5  # float32 positions on the wire
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_the_default_demo_drives_an_autopilot_like_vehicle_judged_by_the_truth():
    """By default the SITL reports its state as ArduPilot does (lagged, biased, noisy) and the
    demo's figures come from the SITL's truth beside the service's belief."""
    proc = subprocess.run(
        [sys.executable, "-m", "smlc_rover.cli", "demo", "--json"],
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert proc.returncode == 0, proc.stderr
    demo = json.loads(proc.stdout)
    # a step per position: the profile leaves out 15 % of them (measured: 5143 of 6001 periods)
    assert demo["profile"] == "autopilot" and 0.7 * 6001 < demo["samples_active"] < 0.95 * 6001
    assert demo["truth_records"] == 6000  # one per period of the 60 s
    assert 0.003 <= demo["belief_vs_truth_rms_late"] <= 0.02  # noisy, but the belief holds
    assert demo["true_rms_error_late"] <= 0.02, demo  # measured 0.0109 (ArduPilot: 0.0104-0.0126)
    assert demo["uc_share_late"] <= 0.4, demo  # measured 0.32 (ArduPilot: 0.11-0.13)


WALL_CLOCK_FIELDS = {"step_latency_us", "wall_time"}
"""Measurements of the machine, not of the run: the only fields allowed to differ."""


def _without_wall_clock(items: list[dict]) -> list[dict]:
    return [{k: v for k, v in item.items() if k not in WALL_CLOCK_FIELDS} for item in items]


def test_two_lockstep_runs_under_a_cpu_hog_give_the_same_telemetry_sample_for_sample():
    hog = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        runs = [run_demo("stop-and-go", 8.0) for _ in range(2)]
    finally:
        hog.kill()
        hog.wait()
    first, second = runs
    # a step per position the autopilot profile delivers (it leaves out 15 %), the same in both
    assert 0.7 * 801 < first.metrics["samples_active"] < 801 and first.metrics["samples_dropped"] == 0
    assert first.samples[0]["time"] <= 0.02 and first.samples[-1]["time"] >= 7.95
    assert _without_wall_clock(first.samples) == _without_wall_clock(second.samples)
    assert _without_wall_clock(first.events) == _without_wall_clock(second.events)

    def figures(run):  # as JSON, so that NaN equals NaN
        return json.dumps(
            {k: v for k, v in run.metrics.items() if k not in ("wall_s", "realtime_factor")}, sort_keys=True
        )

    assert figures(first) == figures(second)


def test_in_standby_the_service_still_steps_the_lockstep_sitl_and_sends_no_throttle():
    run = run_rig(
        demo_service_config("stop-and-go"), "stop-and-go", 2.0, ["--lockstep"], arm=False
    )  # the pilot leaves the rover disarmed
    assert [round(s["time"] * 100) for s in run.samples] == list(range(201))
    assert {s["state"] for s in run.samples} == {"STANDBY"}
    assert "SYSTEM_TIME" in run.link_sent and run.link_sent["SYSTEM_TIME"] >= 201
    assert "MANUAL_CONTROL" not in run.link_sent and "RC_CHANNELS_OVERRIDE" not in run.link_sent
