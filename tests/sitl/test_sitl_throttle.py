"""Throttle in: accepted only in MANUAL while armed from the GCS id; timeout, HOLD, disarm."""

from __future__ import annotations

from sitl_helpers import arm_manual, command, mavlink, until, wait_for

from sitl.autopilot import HOLD
from sitl.lockstep_client import LockstepClient, PeriodState


def test_throttle_only_when_armed_in_manual_from_the_gcs(start_sitl) -> None:
    running = start_sitl()
    ep = running.endpoint
    conn = running.client()
    wait_for(conn, "HEARTBEAT")
    conn.mav.manual_control_send(1, 0, 0, 800, 0, 0)  # disarmed: refused
    assert until(lambda: ep.counters.refused == 1) and ep.autopilot.override is None
    arm_manual(conn)
    conn.mav.manual_control_send(1, 0, 0, 500, 0, 0)
    assert until(lambda: ep.autopilot.override == 0.5)
    conn.mav.manual_control_send(2, 0, 0, 900, 0, 0)  # MANUAL_CONTROL for another system
    conn.mav.manual_control_send(0, 0, 0, 900, 0, 0)  # ArduPilot wants its own id, not 0
    assert until(lambda: ep.counters.not_for_us == 2) and ep.autopilot.override == 0.5
    other = running.client(sysid=42)
    other.mav.manual_control_send(1, 0, 0, -900, 0, 0)
    other.mav.rc_channels_override_send(1, 1, 0, 0, 1000, 0, 0, 0, 0, 0)
    assert until(lambda: ep.links[0].strangers_total == 3) and ep.autopilot.override == 0.5
    conn.mav.rc_channels_override_send(1, 1, 65535, 65535, 1250, 65535, 65535, 65535, 65535, 65535)
    assert until(lambda: ep.autopilot.override == -0.5)
    conn.mav.rc_channels_override_send(1, 1, 1900, 65535, 65535, 65535, 65535, 65535, 65535, 65535)
    conn.mav.param_set_send(1, 1, b"RCMAP_THROTTLE", 1, mavlink.MAV_PARAM_TYPE_INT32)
    wait_for(conn, "PARAM_VALUE", 1, lambda m: m.param_id == "RCMAP_THROTTLE")
    assert ep.autopilot.override == -0.5  # channel 1 was not the throttle then
    conn.mav.rc_channels_override_send(1, 1, 1900, 65535, 65535, 65535, 65535, 65535, 65535, 65535)
    assert until(lambda: ep.autopilot.override == 0.8)
    assert until(lambda: ep.world.sample.throttle == 0.8)
    assert wait_for(conn, "VFR_HUD", 1, lambda m: m.throttle == 80)
    assert command(conn, mavlink.MAV_CMD_DO_SET_MODE, 1, HOLD) == mavlink.MAV_RESULT_ACCEPTED
    conn.mav.manual_control_send(1, 0, 0, 500, 0, 0)  # not MANUAL: refused
    assert until(lambda: ep.counters.refused == 2)
    assert until(lambda: ep.world.sample.braking)


def test_override_timeout_stops_driving_and_says_so(start_sitl) -> None:
    running = start_sitl("link.override_timeout=0.3")
    ep = running.endpoint
    conn = running.client()
    wait_for(conn, "HEARTBEAT")
    arm_manual(conn)
    conn.mav.manual_control_send(1, 0, 0, 1000, 0, 0)
    assert until(lambda: ep.world.sample.throttle == 1.0)
    text = wait_for(conn, "STATUSTEXT", 1, lambda m: "timed out" in m.text).text
    assert "0.3 s" in text
    assert ep.autopilot.override is None and ep.world.sample.throttle == 0.0


def test_hold_brakes_to_a_stop(start_sitl) -> None:
    """In lockstep, so that neither a slow client nor a loaded machine changes the run."""
    running = start_sitl("clock.lockstep=true", "link.override_timeout=100")
    ep = running.endpoint
    client = LockstepClient(f"udpout:127.0.0.1:{running.port}")

    def period(throttle: float) -> PeriodState:
        client.send_throttle(throttle)
        client.acknowledge()
        return client.next_period()

    try:
        client.connect()
        client.arm_manual()
        state = client.next_period()
        while state.ego[1] <= 1.0 and state.t < 5.0:
            state = period(1.0)
        assert state.ego[1] > 1.0
        assert client.command(mavlink.MAV_CMD_DO_SET_MODE, 1, HOLD) == mavlink.MAV_RESULT_ACCEPTED
        held = state.t
        while ep.world.sample.ego[1] != 0.0 and state.t < held + 3.0:
            state = period(1.0)  # refused: not MANUAL
        assert ep.world.sample.ego[1] == 0.0 and state.t < held + 3.0
        x = ep.world.sample.ego[0]
        for _ in range(100):  # a simulated second later it has not moved
            state = period(1.0)
        assert ep.world.sample.ego[0] == x and ep.world.sample.braking
    finally:
        client.close()
