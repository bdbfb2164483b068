"""Issue 12, the SITL: parameter ranges over MAVLink, a parked rover stays parked."""

from __future__ import annotations

import math
import time

import pytest
from hardening_helpers import flood, received_anything
from sitl_helpers import mavlink, wait_for

from sitl.autopilot import HOLD, Autopilot
from sitl.config import load_config
from sitl.endpoint import make_lead, make_world
from smlc_rover.settings import ConfigError


def replies_until_value(conn, name: str, timeout: float = 3.0) -> list:
    """STATUSTEXT and PARAM_VALUE messages up to the PARAM_VALUE of `name`."""
    seen: list = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = conn.recv_match(type=["STATUSTEXT", "PARAM_VALUE"], blocking=True, timeout=0.1)
        if msg is not None:
            seen.append(msg)
            if msg.get_type() == "PARAM_VALUE" and msg.param_id == name:
                return seen
    raise AssertionError(f"no PARAM_VALUE of {name} within {timeout} s")


@pytest.mark.parametrize(
    "name, value",
    [
        ("SIM_OUTAGE", 1e38),
        ("SIM_LEAD_DROP", 1e38),
        ("SIM_NAN_TIME", 1e9),
        ("SIM_MASS", 1e38),
        ("SIM_UMAX", 1e38),
        ("SIM_TAU", 1e-30),
        ("SIM_DIST_AMP", 1e38),
        ("SIM_SNR_DB", -1e38),
        ("RC_OVERRIDE_TIME", 1e38),
    ],
)
def test_param_set_beyond_the_range_is_refused_and_changes_nothing(start_sitl, name, value):
    running = start_sitl()
    conn = running.client()
    wait_for(conn, "HEARTBEAT")
    table = running.endpoint.vehicle.params
    before = table.at(table.index(name)).get()
    conn.mav.param_set_send(1, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32)
    seen = replies_until_value(conn, name)
    assert seen[-1].param_value == pytest.approx(before, rel=1e-6, abs=1e-6)
    assert table.at(table.index(name)).get() == pytest.approx(before)
    assert any(m.get_type() == "STATUSTEXT" and m.text.startswith(f"{name}: ") for m in seen)


def test_an_outage_parameter_within_its_range_is_taken():
    config = load_config(None, ['link.mavlink=["udpin:127.0.0.1:0"]'])
    from sitl.endpoint import Endpoint

    with Endpoint(config) as ep:
        ep.vehicle.params.set("SIM_OUTAGE", 2.0)
        left = ep.vehicle.params.at(ep.vehicle.params.index("SIM_OUTAGE")).get()
        assert left == pytest.approx(2.0)
        with pytest.raises(ConfigError, match=r"SIM_OUTAGE: 1e\+38 refused: must be in 0..3600"):
            ep.vehicle.params.set("SIM_OUTAGE", 1e38)


@pytest.mark.parametrize("scenario", ["stop-and-go", "lead-braking"])
@pytest.mark.parametrize("offset", [-1.25, 1.0, 1.25])  # the scenarios' d(t) peaks at 1.25 N
@pytest.mark.parametrize("mode", ["disarmed", "hold"])
def test_a_parked_rover_stays_put_whatever_the_disturbance(scenario, offset, mode):
    config = load_config(None, [f"scenario={scenario!r}", f"disturbance.offset={offset}"])
    world = make_world(config, config.clock.dt, *make_lead(config))
    autopilot = Autopilot(config.link.override_timeout)
    if mode == "hold":
        autopilot.set_armed(True)
        autopilot.set_mode(HOLD)
    for _ in range(500):  # 5 s: a rolling start brakes to a stop
        world.step(*autopilot.output(world.t))
    parked = world.plant.state
    for _ in range(1000):  # then 10 s parked
        world.step(*autopilot.output(world.t))
    assert world.plant.state == parked and math.isclose(parked[1], 0.0, abs_tol=1e-12)


def positions_in(conn, seconds: float) -> int:
    """LOCAL_POSITION_NED messages of the vehicle received over `seconds`."""
    count, deadline = 0, time.monotonic() + seconds
    while time.monotonic() < deadline:
        msg = conn.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.05)
        count += msg is not None and msg.get_srcSystem() == 1
    return count


def test_a_flood_from_2000_ports_neither_stalls_the_sitl_nor_is_answered(start_sitl):
    running = start_sitl()
    conn = running.client()
    wait_for(conn, "HEARTBEAT")
    before = positions_in(conn, 1.0)
    flooders = flood(running.port, 2000)
    try:
        during = positions_in(conn, 1.0)
        assert before >= 50 and during >= 0.7 * before, (before, during)
        assert not received_anything(flooders)
        assert running.endpoint.links[0].strangers_total > 0
    finally:
        for s in flooders:
            s.close()


def test_after_a_sigkill_of_the_service_the_override_lapses_after_rc_override_time(tmp_path, start_sitl):
    from process_helpers import Cli
    from sitl_helpers import arm_manual, until

    config = tmp_path / "rover.toml"
    config.write_text('[mavlink]\nendpoint = "udpin:127.0.0.1:0"\n[telemetry]\nenabled = false\n')
    with Cli("run", "--config", config, watch="stderr") as service:
        line = service.wait_line(lambda text: "waiting for vehicle" in text, timeout=30)
        port = line.rsplit("bound 127.0.0.1:", 1)[1].split(")")[0]
        running = start_sitl(
            f'link.mavlink=["udpin:127.0.0.1:0", "udpout:127.0.0.1:{port}"]', "link.override_timeout=0.5"
        )
        ep = running.endpoint
        conn = running.client()
        wait_for(conn, "HEARTBEAT")
        arm_manual(conn)
        service.wait_line(lambda text: "-> ACTIVE" in text, timeout=30)
        assert until(lambda: ep.autopilot.override is not None, timeout=10)
        service.proc.kill()
        killed = time.monotonic()
        assert until(lambda: ep.autopilot.override is None, timeout=5)
        assert time.monotonic() - killed < 0.5 + 1.0  # RC_OVERRIDE_TIME, slack for a loaded runner
        assert ep.autopilot.override_timeout == 0.5
