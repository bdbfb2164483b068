"""The endpoint as a ground station sees it, over real UDP on loopback."""

from __future__ import annotations

import time

from sitl_helpers import arm_manual, command, mavlink, until, wait_for

from sitl.autopilot import GUIDED, HOLD, MANUAL


def test_heartbeats_of_vehicle_and_lead_at_1_hz_over_mavlink2(start_sitl) -> None:
    running = start_sitl()
    conn = running.client()
    hb = wait_for(conn, "HEARTBEAT", 1)
    assert (hb.type, hb.autopilot) == (mavlink.MAV_TYPE_GROUND_ROVER, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA)
    assert hb.get_srcComponent() == 1 and hb.custom_mode == MANUAL
    assert hb.get_msgbuf()[0] == mavlink.PROTOCOL_MARKER_V2
    lead = wait_for(conn, "HEARTBEAT", 2)
    assert lead.type == mavlink.MAV_TYPE_GROUND_ROVER
    start = time.monotonic()
    wait_for(conn, "HEARTBEAT", 1)
    wait_for(conn, "HEARTBEAT", 1)
    assert 0.8 < time.monotonic() - start < 2.3


def test_every_command_is_acknowledged(start_sitl) -> None:
    conn = start_sitl().client()
    wait_for(conn, "HEARTBEAT")
    assert command(conn, mavlink.MAV_CMD_NAV_TAKEOFF) == mavlink.MAV_RESULT_UNSUPPORTED
    assert command(conn, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 3) == mavlink.MAV_RESULT_DENIED
    assert command(conn, mavlink.MAV_CMD_REQUEST_MESSAGE, 148) == mavlink.MAV_RESULT_ACCEPTED
    version = wait_for(conn, "AUTOPILOT_VERSION")
    assert version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert command(conn, mavlink.MAV_CMD_REQUEST_MESSAGE, 9999) == mavlink.MAV_RESULT_DENIED
    assert command(conn, mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1) == 0
    assert command(conn, mavlink.MAV_CMD_GET_HOME_POSITION) == mavlink.MAV_RESULT_ACCEPTED
    wait_for(conn, "HOME_POSITION")
    # The lead answers for itself.
    assert command(conn, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=2) == mavlink.MAV_RESULT_UNSUPPORTED
    assert command(conn, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, 32, target=2) == 0
    assert wait_for(conn, "MESSAGE_INTERVAL", 2).interval_us == 10_000
    conn.mav.command_int_send(1, 1, 0, mavlink.MAV_CMD_DO_SET_MODE, 0, 0, 1, HOLD, 0, 0, 0, 0, 0)
    ack = wait_for(conn, "COMMAND_ACK", 1, lambda m: m.command == mavlink.MAV_CMD_DO_SET_MODE)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED and ack.target_system == 255
    assert wait_for(conn, "HEARTBEAT", 1, lambda m: m.custom_mode == HOLD)


def test_set_message_interval_changes_the_stream(start_sitl) -> None:
    running = start_sitl()
    conn = running.client()
    wait_for(conn, "HEARTBEAT")
    assert command(conn, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 74, 50_000) == 0  # VFR_HUD
    assert command(conn, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, 74) == 0
    assert wait_for(conn, "MESSAGE_INTERVAL").interval_us == 50_000
    assert command(conn, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 32, -1) == 0
    assert command(conn, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 11030, 1000) == mavlink.MAV_RESULT_DENIED
    ep = running.endpoint
    changed = ep.t
    assert until(lambda: ep.t >= changed + 0.1)  # what was in flight has arrived
    while conn.recv_msg() is not None:
        pass
    drained = ep.t
    assert until(lambda: ep.t >= drained + 0.3)
    seen = []
    while (msg := conn.recv_msg()) is not None:
        seen.append((msg.get_srcSystem(), msg.get_type()))
    assert (1, "LOCAL_POSITION_NED") not in seen and (2, "LOCAL_POSITION_NED") in seen


def test_arming_and_modes(start_sitl) -> None:
    running = start_sitl()
    conn = running.client()
    wait_for(conn, "HEARTBEAT")
    arm_manual(conn)
    assert wait_for(conn, "STATUSTEXT").text == "Armed"
    hb = wait_for(conn, "HEARTBEAT", 1, lambda m: m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
    assert hb.system_status == mavlink.MAV_STATE_ACTIVE
    conn.mav.set_mode_send(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED)
    ack = wait_for(conn, "COMMAND_ACK", 1, lambda m: m.command == mavlink.MAVLINK_MSG_ID_SET_MODE)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED and running.endpoint.autopilot.mode == GUIDED
    assert command(conn, mavlink.MAV_CMD_DO_SET_MODE, 1, 10) == mavlink.MAV_RESULT_FAILED
    assert command(conn, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0) == 0
    wait_for(conn, "HEARTBEAT", 1, lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


def test_parameters_listed_read_set_and_applied(start_sitl) -> None:
    running = start_sitl()
    conn = running.client()
    wait_for(conn, "HEARTBEAT")
    conn.mav.param_request_list_send(1, 1)
    first = wait_for(conn, "PARAM_VALUE")
    values = {first.param_index: first}
    while len(values) < first.param_count:
        msg = wait_for(conn, "PARAM_VALUE")
        values[msg.param_index] = msg
    names = {m.param_id for m in values.values()}
    assert {"SIM_MASS", "RC_OVERRIDE_TIME", "SYSID_MYGCS", "STAT_BAD_CRC"} <= names
    assert all(len(n) <= 16 for n in names)
    conn.mav.param_request_read_send(1, 1, b"SIM_MASS", -1)
    assert wait_for(conn, "PARAM_VALUE", 1, lambda m: m.param_id == "SIM_MASS").param_value == 9.0
    conn.mav.param_request_read_send(1, 1, b"", 0)
    assert wait_for(conn, "PARAM_VALUE", 1, lambda m: m.param_index == 0).param_id == "SIM_MASS"
    conn.mav.param_set_send(1, 1, b"SIM_MASS", 12.5, mavlink.MAV_PARAM_TYPE_REAL32)
    assert wait_for(conn, "PARAM_VALUE", 1, lambda m: m.param_id == "SIM_MASS").param_value == 12.5
    assert running.endpoint.world.plant.params.mass == 12.5
    conn.mav.param_set_send(1, 1, b"SIM_MASS", -1.0, mavlink.MAV_PARAM_TYPE_REAL32)
    assert wait_for(conn, "STATUSTEXT").text.startswith("SIM_MASS: mass: must be > 0")
    assert wait_for(conn, "PARAM_VALUE", 1, lambda m: m.param_id == "SIM_MASS").param_value == 12.5
    conn.mav.param_request_list_send(2, 1)
    assert wait_for(conn, "PARAM_VALUE", 2).param_id == "SYSID_THISMAV"
    conn.mav.param_set_send(1, 1, b"SYSID_MYGCS", 254, mavlink.MAV_PARAM_TYPE_INT32)
    assert until(lambda: running.endpoint.handlers.policy.gcs_sysid == 254)
    conn.mav.param_request_list_send(1, 1)  # we are no longer the GCS: ignored, counted
    assert until(lambda: running.endpoint.counters.foreign >= 1)


def test_mission_and_timesync(start_sitl) -> None:
    conn = start_sitl().client()
    wait_for(conn, "HEARTBEAT")
    conn.mav.mission_request_list_send(1, 1, mavlink.MAV_MISSION_TYPE_FENCE)
    count = wait_for(conn, "MISSION_COUNT")
    assert count.count == 0 and count.mission_type == mavlink.MAV_MISSION_TYPE_FENCE
    conn.mav.mission_count_send(1, 1, 3)
    assert wait_for(conn, "MISSION_ACK").type == mavlink.MAV_MISSION_UNSUPPORTED
    conn.mav.timesync_send(0, 123456)
    reply = wait_for(conn, "TIMESYNC")
    assert reply.ts1 == 123456 and reply.tc1 > 0


def test_state_messages_are_consistent(start_sitl) -> None:
    conn = start_sitl("home.heading=90").client()
    lpn = wait_for(conn, "LOCAL_POSITION_NED", 2)
    assert abs(lpn.x) < 1e-6 and lpn.y > 0 and lpn.vy == 1.0  # the lead drives east at 1 m/s
    gpi = wait_for(conn, "GLOBAL_POSITION_INT", 2)
    assert gpi.lon > 1491652370 and gpi.hdg == 9000 and gpi.vy == 100
    rng = wait_for(conn, "DISTANCE_SENSOR")
    assert rng.orientation == mavlink.MAV_SENSOR_ROTATION_NONE and rng.max_distance == 4000
    assert abs(rng.current_distance - lpn.y * 100) < 20
    assert abs(wait_for(conn, "ATTITUDE").yaw - 1.5708) < 1e-3
    assert abs(wait_for(conn, "HIGHRES_IMU").zacc + 9.80665) < 1e-4
    assert wait_for(conn, "SYS_STATUS").errors_comm == 0
    assert wait_for(conn, "SYSTEM_TIME").time_boot_ms > 0
    origin = wait_for(conn, "GPS_GLOBAL_ORIGIN")
    assert origin.latitude == round(-35.363262 * 1e7)


def test_ftp_requests_are_refused_at_once(start_sitl) -> None:
    conn = start_sitl().client()
    wait_for(conn, "HEARTBEAT")
    request = [7, 0, 0, 4, 0, 0, 0, 0] + [0] * 243  # seq 7, OpenFileRO
    conn.mav.file_transfer_protocol_send(0, 1, 1, request)
    reply = bytes(wait_for(conn, "FILE_TRANSFER_PROTOCOL").payload)
    assert (reply[0], reply[3], reply[5], reply[12]) == (8, 129, 4, 7)  # NAK UnknownCommand
