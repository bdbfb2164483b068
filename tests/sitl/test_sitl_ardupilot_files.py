"""The files shipped for ArduPilot SITL: the parameter file, the service config, the documented commands."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

import sitl  # noqa: F401  (selects MAVLink 2: must come before pymavlink)

# isort: split
from sitl.config import SitlConfig, load_config
from sitl.json_backend import home_argument
from smlc_rover.rig.demo import demo_service_config
from smlc_rover.service.config import load_service_config
from smlc_rover.settings import to_mapping

ROOT = Path(__file__).resolve().parents[2]
PARM = ROOT / "config" / "ardupilot-rover.parm"
SERVICE = ROOT / "config" / "rover-ardupilot.toml"
README = ROOT / "README.md"
ARDUPILOT_DOC = ROOT / "docs" / "ardupilot.md"
AP_MAX_NAME = 16
AP_LINE = 100
"""AP_Param reads a defaults file in 100-byte lines (fgets) and names of at most 16 chars."""


def parse_parm(text: str) -> dict[str, float]:
    """NAME VALUE lines as AP_Param::parse_param_line reads them ('#' comments, ', =\\t' separators)."""
    params: dict[str, float] = {}
    for number, line in enumerate(text.splitlines(), start=1):
        assert len(line.encode()) < AP_LINE - 1 and line.isascii(), f"line {number} too long"
        if not line.strip() or line.startswith("#"):
            continue
        tokens = re.split(r"[, =\t]+", line.strip())
        assert len(tokens) == 2, f"line {number}: not NAME VALUE: {line!r}"
        name, value = tokens
        assert re.fullmatch(r"[A-Z][A-Z0-9_]*", name) and len(name) <= AP_MAX_NAME, name
        assert name not in params, f"{name} twice"
        params[name] = float(value)
    return params


@pytest.fixture(scope="module")
def parm() -> dict[str, float]:
    return parse_parm(PARM.read_text())


def test_parm_parses_and_rejects_bad_lines(parm) -> None:
    assert len(parm) > 20
    for bad in ("NAME", "NAME 1 2", "lower 1", "A_VERY_LONG_PARAMETER_NAME 1", "X " + "1" * 120):
        with pytest.raises(AssertionError):
            parse_parm(bad)


def test_parm_matches_the_service_and_the_backend(parm) -> None:
    service = load_service_config(SERVICE, [])
    sim = SitlConfig()
    assert parm["SYSID_MYGCS"] == parm["MAV_GCS_SYSID"] == service.mavlink.source_system
    assert 0 < parm["RC_OVERRIDE_TIME"] < service.failsafe.heartbeat_timeout
    assert parm["RCMAP_THROTTLE"] == service.mavlink.rc_throttle_channel
    assert (parm["RC3_MIN"], parm["RC3_TRIM"], parm["RC3_MAX"], parm["RC3_DZ"]) == (
        service.mavlink.rc_pwm_min,
        service.mavlink.rc_pwm_trim,
        service.mavlink.rc_pwm_max,
        0,
    )
    channel = sim.ardupilot.throttle_channel
    assert parm[f"SERVO{channel}_FUNCTION"] == 70, "the backend reads the throttle output"
    assert parm[f"SERVO{channel}_TRIM"] == 1500
    assert (parm["RNGFND1_TYPE"], parm["RNGFND1_ORIENT"]) == (100, 0)
    assert (parm["RNGFND1_MIN"], parm["RNGFND1_MAX"]) == (sim.sensor.range_min, sim.sensor.range_max)
    assert (parm["RNGFND1_MIN_CM"], parm["RNGFND1_MAX_CM"]) == (
        100 * sim.sensor.range_min,
        100 * sim.sensor.range_max,
    )
    assert parm["SIM_RATE_HZ"] > parm["SCHED_LOOP_RATE"] >= service.control.rate_hz
    assert parm["MOT_SLEWRATE"] == 0 and service.control.slew_rate == 0
    assert parm["INITIAL_MODE"] == 0 and parm["ARMING_REQUIRE"] == 0
    assert parm["FS_GCS_ENABLE"] == 1 and parm["FS_ACTION"] == 2


def test_service_config_is_the_demos_paper_acc_against_the_backend() -> None:
    """config/rover-ardupilot.toml is the realistic demo's paper-acc (the autopilot profile was
    modelled on ArduPilot) but for the link and the trigger."""
    service = load_service_config(SERVICE, [])
    demo = demo_service_config("paper-acc", "autopilot")
    for key in ("spacing", "controller", "cruise", "actuator", "estimator", "alignment"):
        assert to_mapping(getattr(service, key)) == to_mapping(getattr(demo, key)), key
    ideal = demo_service_config("paper-acc", "ideal")
    assert service.controller.smlc.chi > ideal.controller.smlc.chi  # ArduPilot's noise: a wider layer
    # ArduPilot's estimates are not the ideal SITL's (docs/ardupilot.md): the ego filter
    # trusts its biased speed and noisy accel less; the lead's is the ideal demo's.
    assert service.estimator.lead == ideal.estimator.lead
    ego, ideal_ego = service.estimator.ego, ideal.estimator.ego
    assert ego.speed_std > ideal_ego.speed_std and ego.accel_std > ideal_ego.accel_std
    # Both step on each new position; ArduPilot runs in real time, so not on the vehicle's clock.
    assert (service.control.trigger, demo.control.trigger) == ("ego_position", "lockstep")
    sim = SitlConfig()
    assert service.lead.source == "mavlink" and service.mavlink.lead_system == sim.lead.sysid
    assert service.mavlink.track_heading_deg == sim.home.heading
    assert service.mavlink.vehicle_system == 1 and service.mavlink.endpoint.startswith("udpin:")


def _commands(readme: str, program: str) -> list[list[str]]:
    return [
        shlex.split(line, comments=True) for line in readme.splitlines() if line.startswith(program + " ")
    ]


def _option(argv: list[str], name: str) -> str:
    return argv[argv.index(name) + 1]


def _ardurover_commands(doc: str) -> list[list[str]]:
    """The ardurover argv of each `(cd "$dir" && exec "$ARDUROVER" ...)` line."""
    return [
        shlex.split(line.split('exec "$ARDUROVER"', 1)[1].rsplit(")", 1)[0])
        for line in doc.splitlines()
        if 'exec "$ARDUROVER"' in line
    ]


def test_documented_commands_match_the_configs() -> None:
    doc = ARDUPILOT_DOC.read_text()
    ardurover = _ardurover_commands(doc)[0]  # the three commands (the service on SERIAL1)
    (sim_vehicle,) = [
        shlex.split(line.split("`sim_vehicle.py", 1)[1].split("`", 1)[0])
        for line in doc.splitlines()
        if "`sim_vehicle.py -v Rover" in line
    ]
    backend = load_config(None, [])
    service = load_service_config(SERVICE, [])
    location = home_argument(backend.home)
    assert _option(ardurover, "--home") == location
    assert f"--custom-location={location}" in sim_vehicle
    assert _option(ardurover, "--model") == f"JSON:{backend.ardupilot.address}"
    assert _option(ardurover, "--defaults") == "$parm"
    assert 'parm="$PWD/config/ardupilot-rover.parm"' in doc
    service_port = service.mavlink.endpoint.rsplit(":", 1)[1]
    assert _option(ardurover, "--serial1") == f"udpclient:127.0.0.1:{service_port}"
    lead_port = backend.ardupilot.lead_links[0].rsplit(":", 1)[1]
    assert _option(ardurover, "--serial2") == f"udpclient:127.0.0.1:{lead_port}"
    assert f"--serial2 udpclient:127.0.0.1:{lead_port}" in sim_vehicle
    runs = [argv for argv in _commands(doc, "smlc-rover") if argv[1] == "run"]
    assert runs and all((ROOT / _option(argv, "--config")).is_file() for argv in runs)
    assert any(
        argv[:4] == ["smlc-sitl", "--ardupilot-json", "--scenario", "paper-acc"]
        for argv in _commands(doc, "smlc-sitl")
    )
    assert "docs/ardupilot.md" in README.read_text()
