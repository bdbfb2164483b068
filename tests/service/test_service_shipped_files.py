"""The shipped config/ files: rover.toml equals the built-in defaults; the unit file verifies."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from smlc_rover.service.config import ServiceConfig, load_service_config
from smlc_rover.settings import to_mapping

CONFIG = Path(__file__).resolve().parents[2] / "config"


def test_rover_toml_is_the_built_in_defaults():
    shipped = to_mapping(load_service_config(CONFIG / "rover.toml", []))
    assert shipped == to_mapping(ServiceConfig())
    assert shipped["checkpoint"]["path"] is None  # works outside systemd: nothing to write


def test_the_unit_checkpoints_in_its_state_directory():
    unit = (CONFIG / "smlc-rover.service").read_text()
    assert "StateDirectory=smlc-rover" in unit
    assert "--set checkpoint.path=%S/smlc-rover/learned.json" in unit


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="needs systemd-analyze")
def test_systemd_analyze_verify_accepts_the_unit(tmp_path):
    unit = (CONFIG / "smlc-rover.service").read_text()
    executable = Path(sys.executable).parent / "smlc-rover"
    assert "/opt/smlc-rover/venv/bin/smlc-rover" in unit and "Type=notify" in unit
    local = tmp_path / "smlc-rover.service"
    local.write_text(unit.replace("/opt/smlc-rover/venv/bin/smlc-rover", str(executable)))
    proc = subprocess.run(
        ["systemd-analyze", "verify", str(local)], capture_output=True, text=True, timeout=60
    )
    problems = [line for line in (proc.stdout + proc.stderr).splitlines() if "smlc-rover" in line]
    assert proc.returncode == 0 and not problems, proc.stdout + proc.stderr
