"""Real time: message rates, link faults (latency, outage, drop), TCP links."""

from __future__ import annotations

import time

from sitl_helpers import command, mavlink, mavutil, until, wait_for

from sitl.mavlink_out import message_name


def _count(conn, seconds: float) -> dict[tuple[int, str], int]:
    """Messages received per (system, type) during `seconds` of wall time."""
    counts: dict[tuple[int, str], int] = {}
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        msg = conn.recv_match(blocking=True, timeout=deadline - time.monotonic())
        if msg is not None:
            key = (msg.get_srcSystem(), msg.get_type())
            counts[key] = counts.get(key, 0) + 1
    return counts


def test_rates_within_ten_percent_of_the_requested_interval(start_sitl) -> None:
    conn = start_sitl().client()
    wait_for(conn, "HEARTBEAT")
    requested = {32: 20_000, 30: 40_000, 74: 200_000}  # LPN 50 Hz, ATTITUDE 25 Hz, VFR_HUD 5 Hz
    for msg_id, interval in requested.items():
        assert command(conn, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval) == 0
    counts = _count(conn, 2.0)
    for msg_id, interval in requested.items():
        expected = 2.0 / (interval * 1e-6)
        assert abs(counts[(1, message_name(msg_id))] - expected) <= 0.1 * expected, counts
    assert abs(counts[(2, "LOCAL_POSITION_NED")] - 200) <= 20
    assert 1 <= counts[(1, "HEARTBEAT")] <= 3 and 1 <= counts[(2, "HEARTBEAT")] <= 3


def test_latency_delays_what_the_vehicle_sends(start_sitl) -> None:
    running = start_sitl("faults.latency=0.25")
    conn = running.client()
    lpn = wait_for(conn, "LOCAL_POSITION_NED")
    lag = running.endpoint.t - lpn.time_boot_ms / 1000.0
    assert 0.2 <= lag <= 0.35


def test_outage_silences_the_link_both_ways(start_sitl) -> None:
    running = start_sitl()
    ep = running.endpoint
    conn = running.client()
    wait_for(conn, "HEARTBEAT")
    conn.mav.param_set_send(1, 1, b"SIM_OUTAGE", 0.5, mavlink.MAV_PARAM_TYPE_REAL32)
    assert wait_for(conn, "PARAM_VALUE", 1, lambda m: m.param_id == "SIM_OUTAGE").param_value == 0.5
    time.sleep(0.1)
    while conn.recv_msg() is not None:
        pass
    conn.mav.param_request_read_send(1, 1, b"SIM_MASS", -1)
    assert until(lambda: ep.counters.fault_dropped >= 1)
    assert _count(conn, 0.25) == {}
    assert wait_for(conn, "LOCAL_POSITION_NED", timeout=1).time_boot_ms / 1000.0 >= 0.5


def test_drop_probability_loses_about_that_share(start_sitl) -> None:
    conn = start_sitl("faults.drop_probability=0.5").client()
    for _ in range(10):
        conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    counts = _count(conn, 1.0)
    assert 30 <= counts.get((1, "LOCAL_POSITION_NED"), 0) <= 70


def test_tcp_link_serves_and_survives_a_reconnect(start_sitl) -> None:
    running = start_sitl('link.mavlink=["tcpin:127.0.0.1:0"]')
    for _ in range(2):
        conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{running.port}", source_system=255)
        assert wait_for(conn, "HEARTBEAT").type == mavlink.MAV_TYPE_GROUND_ROVER
        assert command(conn, mavlink.MAV_CMD_REQUEST_MESSAGE, 148) == 0
        conn.close()

