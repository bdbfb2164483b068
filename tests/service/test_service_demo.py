"""End to end: `smlc-rover demo` runs the SITL in lockstep, the service and a telemetry subscriber."""

import json
import subprocess
import sys

import pytest

from smlc_rover.sim.closed_loop import simulate
from smlc_rover.sim.config import build_run_config
from smlc_rover.sim.metrics import compute_metrics


def test_demo_paper_acc_matches_simulate_and_the_paper_figures(tmp_path):
    png = tmp_path / "demo.png"
    proc = subprocess.run([sys.executable, "-m", "smlc_rover.cli", "demo", "--json",
                           "--plot", str(png)], capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr
    demo = json.loads(proc.stdout)
    config = build_run_config("paper-acc", [])
    record = simulate(config)
    offline = compute_metrics(record.columns, config.duration, record.wall_s)
    assert demo["samples_active"] >= 5900 and demo["simulated_s"] == pytest.approx(60.0, abs=0.1)
    tolerance = max(0.1 * offline["rms_error_late"], 0.002)
    assert abs(demo["rms_error_late"] - offline["rms_error_late"]) <= tolerance
    assert abs(demo["uc_share_late"] - offline["uc_share_late"]) <= 0.05
    assert demo["rms_error_late"] <= 0.01 and demo["uc_share_late"] <= 0.10
    assert png.read_bytes()[:4] == b"\x89PNG"
