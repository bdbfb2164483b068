"""Real time: message rates (counted in simulated time), link faults (latency, outage, drop), TCP links."""

from __future__ import annotations

import time

import pytest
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


def _in_window(conn, start_ms: int, end_ms: int) -> dict[tuple[int, str], int]:
    """Messages per (system, type) sent in [start_ms, end_ms) of simulated time: stamped ones by
    their time_boot_ms, the others (HEARTBEAT) by the vehicle positions around them."""
    counts: dict[tuple[int, str], int] = {}
    now_ms = -1
    while now_ms < end_ms:
        msg = conn.recv_match(blocking=True, timeout=5.0)
        assert msg is not None, "the SITL went quiet"
        stamp = getattr(msg, "time_boot_ms", None)
        if msg.get_type() == "LOCAL_POSITION_NED" and msg.get_srcSystem() == 1:
            now_ms = stamp
        at = now_ms if stamp is None else stamp
        if start_ms <= at < end_ms:
            key = (msg.get_srcSystem(), msg.get_type())
            counts[key] = counts.get(key, 0) + 1
    return counts


def test_rates_are_the_requested_intervals_in_simulated_time(start_sitl) -> None:
    conn = start_sitl().client()
    wait_for(conn, "HEARTBEAT")
    requested = {32: 20_000, 30: 40_000, 74: 200_000}  # LPN 50 Hz, ATTITUDE 25 Hz, VFR_HUD 5 Hz
    for msg_id, interval in requested.items():
        assert command(conn, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval) == 0
    start = wait_for(conn, "LOCAL_POSITION_NED").time_boot_ms + 100  # the new rates in force
    counts = _in_window(conn, start, start + 2000)
    for msg_id, interval in requested.items():
        expected = 2.0 / (interval * 1e-6)
        assert abs(counts[(1, message_name(msg_id))] - expected) <= 1, counts
    assert abs(counts[(2, "LOCAL_POSITION_NED")] - 200) <= 1
    assert counts[(1, "HEARTBEAT")] == 2 and counts[(2, "HEARTBEAT")] == 2


def test_latency_delays_what_the_vehicle_sends_by_exactly_that_in_lockstep(start_sitl) -> None:
    running = start_sitl("faults.latency=0.25", "clock.lockstep=true")
    conn = running.client()
    lpn = wait_for(conn, "LOCAL_POSITION_NED")  # sent at t = 0, released at t = 0.25
    assert lpn.time_boot_ms == 0 and running.endpoint.t == 0.25


@pytest.mark.realtime
def test_outage_silences_the_link_both_ways(start_sitl) -> None:
    running = start_sitl()
    ep = running.endpoint
    conn = running.client()
    wait_for(conn, "HEARTBEAT")
    conn.mav.param_set_send(1, 1, b"SIM_OUTAGE", 0.5, mavlink.MAV_PARAM_TYPE_REAL32)
    assert wait_for(conn, "PARAM_VALUE", 1, lambda m: m.param_id == "SIM_OUTAGE").param_value == 0.5
    started = ep.t
    assert until(lambda: ep.t >= started + 0.1)  # what was in flight has arrived
    while conn.recv_msg() is not None:
        pass
    conn.mav.param_request_read_send(1, 1, b"SIM_MASS", -1)
    assert until(lambda: ep.counters.fault_dropped >= 1)
    assert _count(conn, 0.25) == {}
    assert wait_for(conn, "LOCAL_POSITION_NED", timeout=1).time_boot_ms / 1000.0 >= 0.5


@pytest.mark.realtime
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
