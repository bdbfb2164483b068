"""`smlc-rover simulate` and friends, as a user runs them (a real subprocess)."""

import csv
import json
import math
import subprocess
import sys

import pytest

REQUIRED = {
    "rms_error",
    "rms_error_late",
    "max_abs_error_late",
    "uc_share_late",
    "min_gap_m",
    "collided",
    "k_final",
    "alpha_final",
    "q_final",
    "control_effort",
    "max_abs_jerk",
    "saturated_fraction",
    "steps",
    "wall_s",
    "realtime_factor",
}


def smlc_rover(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "smlc_rover.cli", *args], capture_output=True, text=True, timeout=120
    )


def test_simulate_json_csv_and_plot(tmp_path):
    csv_path, png_path = tmp_path / "run.csv", tmp_path / "run.png"
    proc = smlc_rover(
        "simulate",
        "--scenario",
        "paper-acc",
        "--duration",
        "6",
        "--json",
        "--csv",
        str(csv_path),
        "--plot",
        str(png_path),
    )
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads(proc.stdout)
    assert REQUIRED <= set(metrics) and metrics["steps"] == 600
    with csv_path.open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 600
    for column in (
        "t",
        "lead_x",
        "ego_x",
        "ego_v",
        "ego_a",
        "e",
        "e_dot",
        "e_ddot",
        "s",
        "u",
        "u_c",
        "u_n",
        "throttle",
        "k",
        "alpha",
        "q",
    ):
        assert all(math.isfinite(float(r[column])) for r in rows), column
    assert png_path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_lead_csv_drives_the_run(tmp_path):
    lead = tmp_path / "lead.csv"
    lead.write_text("t,x\n" + "".join(f"{t},{3 + 1.5 * t}\n" for t in range(0, 21)))
    proc = smlc_rover("simulate", "--lead-csv", str(lead), "--json")
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads(proc.stdout)
    assert metrics["steps"] == 2000 and not metrics["collided"]


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--set", "vehicle.mas=3"], "unknown key vehicle.mas"),
        (["--set", "vehicle.mass=-3"], "vehicle.mass: must be > 0"),
        (["--set", "spacing.headway=fast"], "spacing.headway: expected a number"),
        (["--set", "controller.kind=lqr"], "controller.kind"),
        (["--set", "novalue"], "expected key=value"),
        (["--set", "plant_substeps=4"], "plant_substeps: moved to vehicle.substeps; set it there"),
        (["--set", "vehicle.substeps=0"], "vehicle.substeps: must be finite and in 1..100"),
        (["--scenario", "moon"], "scenario 'moon' is unknown"),
        (["--lead-csv", "/nonexistent/lead.csv"], "lead CSV"),
    ],
)
def test_bad_input_is_a_clear_error_not_a_traceback(args, fragment):
    proc = smlc_rover("simulate", *args)
    assert proc.returncode == 2
    assert fragment in proc.stderr and "Traceback" not in proc.stderr


def test_bad_lead_csv_contents(tmp_path):
    lead = tmp_path / "lead.csv"
    lead.write_text("t,x\n0,1\n0,2\n")
    proc = smlc_rover("simulate", "--lead-csv", str(lead))
    assert proc.returncode == 2 and "column t must increase" in proc.stderr


def test_print_config_reaches_every_documented_key():
    proc = smlc_rover(
        "simulate",
        "--scenario",
        "paper-noise",
        "--print-config",
        "--set",
        "vehicle.mass=12",
        "--set",
        "disturbance.step_size=0.5",
    )
    config = json.loads(proc.stdout)
    assert config["vehicle"]["mass"] == 12 and config["disturbance"]["step_size"] == 0.5
    assert config["noise"]["snr_db"] == 50 and config["controller"]["smlc"]["lam"] == 2
    assert config["spacing"] == {"headway": 0.0, "standstill": 0.0}
