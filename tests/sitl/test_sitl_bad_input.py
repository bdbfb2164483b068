"""Bad input and signing: ignored, counted, never a crash, never a throttle change."""

from __future__ import annotations

import random
import socket
import time

from pymavlink import mavutil
from signing_helpers import FORGED_LINK_IDS, GENUINE_LINK_ID, forged_datagram
from sitl_helpers import arm_manual, command, mavlink, until, wait_for

ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM


def _frame(conn, msg) -> bytes:
    """`msg` packed as `conn`'s system, advancing its sequence number."""
    frame = msg.pack(conn.mav)
    conn.mav.seq = (conn.mav.seq + 1) % 256
    return frame


def _armed_at_half_throttle(running):
    conn = running.client()
    wait_for(conn, "HEARTBEAT")
    arm_manual(conn)
    conn.mav.manual_control_send(1, 0, 0, 500, 0, 0)
    assert until(lambda: running.endpoint.autopilot.override == 0.5)
    return conn


def test_bad_frames_are_counted_and_change_nothing(start_sitl) -> None:
    running = start_sitl("link.override_timeout=100")
    ep = running.endpoint
    conn = _armed_at_half_throttle(running)
    full = mavlink.MAVLink_manual_control_message(1, 0, 0, -1000, 0, 0)
    bad_crc = bytearray(_frame(conn, full))
    bad_crc[-1] ^= 0xFF
    conn.write(bytes(bad_crc))
    conn.write(_frame(conn, full)[:9])  # truncated
    conn.write(bytes([0x01, 0x02, 0x03, 0x55, 0xAA]))  # no frame at all
    unknown = bytes([0xFD, 2, 0, 0, 7, 255, 190, 0xEF, 0xCD, 0xAB, 1, 2, 0, 0])
    conn.write(unknown)
    flagged = bytearray(_frame(conn, full))
    flagged[2] = 0x02  # an incompatibility flag nobody knows
    conn.write(bytes(flagged))
    assert until(
        lambda: (
            (
                ep.counters.bad_crc,
                ep.counters.truncated,
                ep.counters.garbage,
                ep.counters.unknown,
                ep.counters.malformed,
            )
            == (1, 1, 1, 1, 1)
        )
    )
    stranger = running.client(sysid=42)
    stranger.mav.command_long_send(1, 1, ARM, 0, 0, 0, 0, 0, 0, 0, 0)
    stranger.mav.manual_control_send(1, 0, 0, -1000, 0, 0)
    # another address than the GCS's: its heartbeat, the command and the throttle are dropped
    assert until(lambda: ep.links[0].strangers_total >= 3)
    assert ep.autopilot.armed and ep.autopilot.override == 0.5
    conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    text = wait_for(conn, "STATUSTEXT", 1, lambda m: m.text.startswith("Ignored input")).text
    assert "bad_crc=1" in text
    conn.mav.param_request_read_send(1, 1, b"STAT_TRUNCATED", -1)
    value = wait_for(conn, "PARAM_VALUE", 1, lambda m: m.param_id == "STAT_TRUNCATED")
    assert value.param_value == 1
    assert wait_for(conn, "SYS_STATUS").errors_comm == ep.counters.bad_total()


def test_random_bytes_never_crash_nor_drive(start_sitl) -> None:
    running = start_sitl("link.override_timeout=100")
    ep = running.endpoint
    conn = _armed_at_half_throttle(running)
    rng = random.Random(7)
    valid = _frame(conn, mavlink.MAVLink_manual_control_message(1, 0, 0, 1000, 0, 0))
    for _ in range(300):
        junk = bytearray(rng.randbytes(rng.randint(1, 300)))
        for _ in range(rng.randint(0, 3)):  # frame starts and pieces of real frames
            junk[rng.randrange(len(junk))] = rng.choice([0xFD, 0xFE])
        cut = rng.randrange(len(valid))
        conn.write(bytes(junk) + valid[cut + 1 :] if cut else bytes(junk))
    assert until(lambda: ep.counters.bad_total() >= 300)
    assert command(conn, mavlink.MAV_CMD_REQUEST_MESSAGE, 148) == mavlink.MAV_RESULT_ACCEPTED
    assert running.thread.is_alive() and ep.autopilot.override == 0.5


def test_signing_rejects_unsigned_and_wrongly_signed_input(start_sitl, tmp_path) -> None:
    key = bytes(range(32))
    (tmp_path / "key").write_text(key.hex())
    running = start_sitl(f'link.signing_key="{tmp_path / "key"}"')
    ep = running.endpoint
    unsigned = running.client()
    unsigned.mav.command_long_send(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert until(lambda: ep.counters.unsigned >= 2) and not ep.autopilot.armed
    forger = running.client()
    forger.setup_signing(bytes(32), sign_outgoing=True)
    forger.mav.command_long_send(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)
    assert until(lambda: ep.counters.bad_signature >= 1) and not ep.autopilot.armed
    signed = running.client()
    signed.setup_signing(key, sign_outgoing=True)
    signed.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    assert command(signed, ARM, 1) == mavlink.MAV_RESULT_ACCEPTED
    hb = wait_for(signed, "HEARTBEAT")
    assert hb._signed and hb.get_msgbuf()[2] & mavlink.MAVLINK_IFLAG_SIGNED
    assert ep.autopilot.armed


def test_non_finite_command_parameters_are_denied_not_a_crash(start_sitl) -> None:
    running = start_sitl()
    conn = running.client()
    wait_for(conn, "HEARTBEAT")
    nan, inf = float("nan"), float("inf")
    for cmd, params in (
        (mavlink.MAV_CMD_REQUEST_MESSAGE, (nan,)),
        (mavlink.MAV_CMD_DO_SET_MODE, (1, nan)),
        (mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (inf, 1000)),
    ):
        assert command(conn, cmd, *params) == mavlink.MAV_RESULT_DENIED
    assert running.endpoint.counters.malformed >= 3
    assert command(conn, ARM, 1) == mavlink.MAV_RESULT_ACCEPTED  # still serving


def test_a_restarted_ground_station_on_a_new_port_is_admitted_once_the_old_one_is_silent(start_sitl) -> None:
    running = start_sitl("link.peer_release_timeout=1")
    first = running.client()
    # pinned to the first ground station's port: streamed to at 100 Hz (the 1 Hz heartbeat
    # could come after the 1 s release on a loaded machine)
    wait_for(first, "LOCAL_POSITION_NED")
    first.close()
    second = running.client()  # a new socket: a new port
    ack = None
    deadline = time.monotonic() + 8.0
    while ack is None and time.monotonic() < deadline:  # as a GCS repeats until answered
        second.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0)
        ack = second.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
    second.close()
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED


def test_a_forged_frame_with_a_huge_timestamp_locks_no_ground_station_out(start_sitl, tmp_path) -> None:
    key = bytes(range(32))
    (tmp_path / "key").write_bytes(key)
    running = start_sitl(f'link.signing_key="{tmp_path / "key"}"')
    ep = running.endpoint
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as stranger:  # before the GCS speaks
        stranger.sendto(forged_datagram(255, 190), ("127.0.0.1", running.port))
    assert until(lambda: ep.counters.bad_signature >= FORGED_LINK_IDS)
    signed = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{running.port}", source_system=255, source_component=190
    )
    try:
        signed.setup_signing(key, sign_outgoing=True, link_id=GENUINE_LINK_ID)  # one of those forged
        signed.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        assert command(signed, ARM, 1) == mavlink.MAV_RESULT_ACCEPTED
        assert ep.autopilot.armed and ep.counters.bad_signature == FORGED_LINK_IDS
    finally:
        signed.close()
