"""VehicleLink over real UDP on loopback, with plain pymavlink peers playing vehicle and lead."""

from __future__ import annotations

import math
import random
import socket
import time
from collections.abc import Callable
from typing import Any

import pytest
from mavlink_helpers import LEAD, VEHICLE, Peer, mavlink, poll_until

from smlc_rover.mavlink import (
    EgoSample,
    EstimatorReport,
    GroundSpeed,
    IntervalResult,
    Invalid,
    LeadSample,
    MavlinkSettings,
    RangeSample,
    VehicleLink,
    VehicleStatus,
    wire,
)
from smlc_rover.mavlink.encoders import INT16_MAX, UINT16_MAX
from smlc_rover.mavlink.messages import SAMPLE_KINDS
from smlc_rover.ports import free_port

MakeLink = Callable[..., tuple[VehicleLink, int]]
MakePeer = Callable[..., Peer]
Connected = Callable[..., tuple[VehicleLink, Peer]]
ARMED_MANUAL = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def of_type(events: list[Any], kind: type) -> list[Any]:
    return [e for e in events if isinstance(e, kind)]


def rover_heartbeat(peer: Peer, base_mode: int = ARMED_MANUAL, mode: int = 0) -> None:
    peer.send(
        peer.mav.heartbeat_encode(
            mavlink.MAV_TYPE_GROUND_ROVER,
            mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode,
            mode,
            mavlink.MAV_STATE_ACTIVE,
        )
    )


def test_heartbeat_identifies_an_onboard_controller_over_mavlink2(connected: Connected) -> None:
    link, vehicle = connected()
    link.send_heartbeat()
    (beat,) = vehicle.collect("HEARTBEAT")
    assert beat.type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER == 18
    assert beat.autopilot == mavlink.MAV_AUTOPILOT_INVALID == 8
    assert (beat.get_srcSystem(), beat.get_srcComponent()) == (255, 191)
    assert beat.get_msgbuf()[0] == 0xFD  # a MAVLink 2 frame
    assert link.counters.sent["HEARTBEAT"] == 1


def test_wait_heartbeat_returns_the_vehicle_status(make_link: MakeLink, make_peer: MakePeer) -> None:
    link, port = make_link()
    vehicle, lead = make_peer(port, VEHICLE), make_peer(port, LEAD)
    rover_heartbeat(lead, mode=4)  # the lead's heartbeat is not the vehicle's
    onboard = make_peer(port, VEHICLE, component=191)
    onboard.send(
        onboard.mav.heartbeat_encode(
            mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0x80, 0, 4
        )
    )
    rover_heartbeat(vehicle, mode=0)
    status = link.wait_heartbeat(10.0)
    assert isinstance(status, VehicleStatus)
    assert status.system_id == VEHICLE and status.armed and status.mode_name == "MANUAL"
    assert vehicle.collect("HEARTBEAT")  # it sent ours meanwhile


@pytest.mark.realtime
def test_wait_heartbeat_times_out(make_link: MakeLink) -> None:
    link, _ = make_link()
    start = time.monotonic()
    assert link.wait_heartbeat(0.2) is None
    assert 0.15 < time.monotonic() - start < 1.0


def answer_interval_commands(
    vehicle: Peer, link: VehicleLink, ignore_first: int = 0, timeout: float = 3.0
) -> tuple[list[Any], list[IntervalResult]]:
    """Play the autopilot: ack every SET_MESSAGE_INTERVAL (after ignoring the first few)."""
    commands: list[Any] = []
    results: list[IntervalResult] = []
    deadline = time.monotonic() + timeout
    while (link.pending_intervals or not results) and time.monotonic() < deadline:
        results += of_type(link.poll(), IntervalResult)
        msg = vehicle.conn.recv_match(type="COMMAND_LONG", blocking=True, timeout=0.01)
        if msg is None:
            continue
        commands.append(msg)
        if len(commands) > ignore_first:
            vehicle.send(vehicle.mav.command_ack_encode(msg.command, mavlink.MAV_RESULT_ACCEPTED))
    results += of_type(poll_until(link, lambda e: bool(e), timeout=0.2), IntervalResult)
    return commands, results


def test_message_intervals_are_requested_and_acked(connected: Connected) -> None:
    link, vehicle = connected()
    rates = {
        mavlink.MAVLINK_MSG_ID_ATTITUDE: 50.0,
        mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 50.0,
        mavlink.MAVLINK_MSG_ID_DISTANCE_SENSOR: 20.0,
    }
    link.request_intervals(rates)
    commands, results = answer_interval_commands(vehicle, link)
    assert [c.command for c in commands] == [mavlink.MAV_CMD_SET_MESSAGE_INTERVAL] * 3
    intervals = {int(c.param1): c.param2 for c in commands}
    assert intervals == {30: 20_000.0, 32: 20_000.0, 132: 50_000.0}
    assert all((c.target_system, c.target_component) == (VEHICLE, 1) for c in commands)
    assert {r.message_id: r.rate_hz for r in results} == rates
    assert all(r.accepted and r.attempts == 1 for r in results)
    assert link.pending_intervals == 0


def test_unacked_interval_request_is_resent_then_acked(connected: Connected) -> None:
    link, vehicle = connected(command_timeout=0.5, command_retries=3)  # the test answers within
    link.request_intervals({mavlink.MAVLINK_MSG_ID_SCALED_IMU: 50.0})
    commands, results = answer_interval_commands(vehicle, link, ignore_first=1)
    assert [c.confirmation for c in commands] == [0, 1]
    assert len(results) == 1 and results[0].accepted and results[0].attempts == 2


def test_interval_request_gives_up_without_blocking(connected: Connected) -> None:
    link, vehicle = connected(command_timeout=0.5, command_retries=1)
    link.request_intervals({mavlink.MAVLINK_MSG_ID_VFR_HUD: 4.0})
    # It returned with the request still pending: it did not wait for an ack or a give-up.
    assert link.pending_intervals == 1
    events = poll_until(link, lambda e: bool(of_type(e, IntervalResult)), timeout=3.0)
    (result,) = of_type(events, IntervalResult)
    assert result.result is None and result.attempts == 2 and not result.accepted
    assert len(vehicle.collect("COMMAND_LONG", count=3, timeout=0.3)) == 2


def test_every_supported_message_decodes_over_the_wire(connected: Connected, make_peer: MakePeer) -> None:
    link, vehicle = connected()
    lead = make_peer(vehicle.port, LEAD)
    yaw = math.radians(90.0)
    m = vehicle.mav
    vehicle.send(m.attitude_encode(10_000, 0, 0, yaw, 0, 0, 0))
    vehicle.send(m.local_position_ned_encode(10_010, 1.0, 12.0, 0, 0.2, 3.0, 0))
    vehicle.send(m.scaled_imu_encode(10_020, -500, 0, -1000, 0, 0, 0, 0, 0, 0))
    vehicle.send(m.highres_imu_encode(10_030_000, 0.4, 0, -9.8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 20, 0))
    vehicle.send(m.vfr_hud_encode(0, 3.0, 90, 40, 0, 0))
    vehicle.send(m.distance_sensor_encode(10_040, 20, 4000, 850, 0, 0, 0, 255))
    lead.send(lead.mav.local_position_ned_encode(55_000, 0.0, 20.5, 0, 0, 2.5, 0))
    wanted = (EgoSample, RangeSample, GroundSpeed, LeadSample)
    events = poll_until(link, lambda e: len([x for x in e if isinstance(x, wanted)]) >= 6)
    ego = of_type(events, EgoSample)
    by_message = {s.message: s for s in ego}
    position = by_message["LOCAL_POSITION_NED"]
    assert position.time == pytest.approx(10.010)
    assert position.measurement.position == pytest.approx(12.0, abs=1e-5)
    assert position.measurement.speed == pytest.approx(3.0, abs=1e-5)
    assert by_message["SCALED_IMU"].measurement.accel == pytest.approx(-0.5 * 9.80665)
    assert by_message["HIGHRES_IMU"].measurement.accel == pytest.approx(0.4, rel=1e-6)
    assert by_message["HIGHRES_IMU"].time == pytest.approx(10.030)
    (speed,) = of_type(events, GroundSpeed)
    assert speed.speed == pytest.approx(3.0) and speed.time == pytest.approx(10.030)
    (rng,) = of_type(events, RangeSample)
    assert rng.distance == pytest.approx(8.5) and rng.time == pytest.approx(10.040)
    (ahead,) = of_type(events, LeadSample)
    assert ahead.time == pytest.approx(55.0)
    assert ahead.measurement.position == pytest.approx(20.5, abs=1e-5)
    assert link.counters.received["ATTITUDE"] == 1 and link.counters.received["VFR_HUD"] == 1


@pytest.fixture
def decoded(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The type of every message built from a frame from now on, by wire's layouts or by
    pymavlink's decode (this process's peers only send)."""
    built: list[str] = []
    lean_message, pymavlink_decode = wire.Layout.message, mavlink.MAVLink.decode

    def lean(layout: wire.Layout, payload: Any, offset: int = 0) -> Any:
        built.append(layout.cls.msgname)
        return lean_message(layout, payload, offset)

    def full(mav: Any, msgbuf: bytearray) -> Any:
        msg = pymavlink_decode(mav, msgbuf)
        built.append(msg.get_type())
        return msg

    monkeypatch.setattr(wire.Layout, "message", lean)
    monkeypatch.setattr(mavlink.MAVLink, "decode", full)
    return built


def zeros(cls: Any) -> Any:
    """A message of `cls` with every field 0."""
    return cls(*(0 for _ in cls.fieldnames))


SERVICE_READS = frozenset({VehicleStatus, EgoSample, LeadSample})
"""What the service reads with a MAVLink lead and no EKF gate (VehicleState.reads)."""
NEVER_READ = [
    zeros(mavlink.MAVLink_sys_status_message),
    zeros(mavlink.MAVLink_gps_raw_int_message),
    zeros(mavlink.MAVLink_rc_channels_message),
    zeros(mavlink.MAVLink_servo_output_raw_message),
    zeros(mavlink.MAVLink_power_status_message),
    mavlink.MAVLink_global_position_int_message(10, 470000000, 80000000, 0, 0, 100, 0, 0, 0),  # its own
]
"""What ArduPilot streams that no Decoder has a handler for (from the vehicle's system)."""
INVALID_IF_DECODED = [
    mavlink.MAVLink_distance_sensor_message(10, 500, 100, 300, 0, 0, 0, 0),  # min > max
    mavlink.MAVLink_vfr_hud_message(0, math.nan, 0, 0, 0, 0),  # NaN groundspeed
]


@pytest.mark.parametrize(
    ("reads", "decoded_too", "invalid"),
    [(SERVICE_READS, [], 0), (SAMPLE_KINDS, ["DISTANCE_SENSOR", "EKF_STATUS_REPORT", "VFR_HUD"], 2)],
    ids=["the service's reads", "every kind"],
)
def test_only_messages_read_are_decoded_and_every_one_is_counted(
    connected: Connected,
    make_peer: MakePeer,
    decoded: list[str],
    reads: Any,
    decoded_too: list[str],
    invalid: int,
) -> None:
    """A message nothing reads is received and counted by type, and ignored as "not used",
    but never decoded: those that would be invalid are not reported."""
    link, vehicle = connected(reads=reads)
    lead = make_peer(vehicle.port, LEAD)
    del decoded[:]  # the fixture's heartbeat
    ekf = mavlink.MAVLink_ekf_status_report_message(0x1F, 0, 0, 0, 0, 0)
    for msg in (*NEVER_READ, *INVALID_IF_DECODED, ekf):
        vehicle.send(msg)
    vehicle.send(vehicle.mav.attitude_encode(20, 0, 0, 0.0, 0, 0, 0))
    vehicle.send(vehicle.mav.local_position_ned_encode(30, 1.0, 0, 0, 0.5, 0, 0))
    lead.send(lead.mav.local_position_ned_encode(40, 6.0, 0, 0, 1.0, 0, 0))
    events = poll_until(link, lambda e: bool(of_type(e, EgoSample) and of_type(e, LeadSample)))
    assert sorted(decoded) == sorted(["ATTITUDE", "LOCAL_POSITION_NED", "LOCAL_POSITION_NED", *decoded_too])
    counters = link.counters
    sent = [msg.get_type() for msg in (*NEVER_READ, *INVALID_IF_DECODED, ekf)]
    assert {name: counters.received[name] for name in sent} == dict.fromkeys(sent, 1)
    assert counters.ignored == {"not used": len(sent) - len(decoded_too)}
    assert counters.invalid_samples == len(of_type(events, Invalid)) == invalid
    assert len(of_type(events, EstimatorReport)) == (EstimatorReport in reads)


def test_messages_left_undecoded_keep_the_pinned_autopilot_alive(
    make_link: MakeLink, make_peer: MakePeer, decoded: list[str]
) -> None:
    """Liveness is the header's: an undecoded message from the autopilot's address keeps the
    pinned autopilot from being released, as a decoded one does; a stranger's is dropped."""
    clock = [0.0]  # the link's clock, stepped by the test
    link, port = make_link(reads=SERVICE_READS, clock=lambda: clock[0], peer_release_timeout=1.0)
    vehicle, stranger = make_peer(port, VEHICLE), make_peer(port, VEHICLE)
    rover_heartbeat(vehicle)
    poll_until(link, lambda e: bool(of_type(e, VehicleStatus)))
    assert link.peer == ("127.0.0.1", vehicle.conn.port.getsockname()[1])
    for step in range(1, 4):
        clock[0] = step * 0.8  # more than the release timeout in all, less between two messages
        vehicle.send(zeros(mavlink.MAVLink_sys_status_message))
        stranger.send(zeros(mavlink.MAVLink_sys_status_message))
        poll_until(link, lambda e: link.counters.received.get("SYS_STATUS", 0) >= step)  # noqa: B023
    assert link.peer is not None and link.counters.peers_released == 0
    assert link.counters.received["SYS_STATUS"] == 3 and link.counters.strangers >= 1
    assert decoded == ["HEARTBEAT"]


def test_nan_fields_arrive_as_invalid_samples(connected: Connected) -> None:
    link, vehicle = connected()
    m = vehicle.mav
    vehicle.send(m.attitude_encode(1, 0, 0, 0.0, 0, 0, 0))
    vehicle.send(m.local_position_ned_encode(2, 1.0, 0.0, 0, math.nan, 0.0, 0))
    vehicle.send(m.highres_imu_encode(3000, math.inf, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 20, 0))
    events = poll_until(link, lambda e: len(of_type(e, Invalid)) >= 2)
    reasons = sorted((i.message, i.reason) for i in of_type(events, Invalid))
    assert reasons == [
        ("HIGHRES_IMU", "xacc=inf is not finite"),
        ("LOCAL_POSITION_NED", "v_north=nan is not finite"),
    ]
    assert not of_type(events, EgoSample)
    assert link.counters.invalid_samples == 2


def test_manual_control_throttle_encoding_seen_by_the_vehicle(connected: Connected) -> None:
    link, vehicle = connected()
    for throttle in (0.42, -0.3, 1.7, math.nan):
        link.send_throttle(throttle)
    link.release_throttle()
    controls = vehicle.collect("MANUAL_CONTROL", count=5)
    assert [c.z for c in controls] == [420, -300, 1000, 0, INT16_MAX]
    assert all(c.target == VEHICLE and c.get_srcSystem() == 255 for c in controls)
    assert [c.y for c in controls] == [0, 0, 0, 0, INT16_MAX]  # steering neutral, then released
    assert all(c.x == INT16_MAX and c.r == INT16_MAX for c in controls)  # unused by Rover
    assert link.counters.nonfinite_throttle == 1
    assert link.counters.sent["MANUAL_CONTROL"] == 5


def test_pilot_steering_leaves_the_steering_axis_alone(connected: Connected) -> None:
    link, vehicle = connected(steering="pilot")
    link.send_throttle(0.1)
    (control,) = vehicle.collect("MANUAL_CONTROL")
    assert (control.y, control.z) == (INT16_MAX, 100)


def test_rc_override_throttle_encoding_seen_by_the_vehicle(connected: Connected) -> None:
    link, vehicle = connected(throttle_output="rc_override", rc_throttle_channel=3)
    link.send_throttle(0.5)
    link.send_throttle(-1.0)
    link.release_throttle()
    overrides = vehicle.collect("RC_CHANNELS_OVERRIDE", count=3)
    assert [o.chan3_raw for o in overrides] == [1750, 1000, 0]
    first = overrides[0]
    assert (first.target_system, first.target_component) == (VEHICLE, 1)
    assert [getattr(first, f"chan{c}_raw") for c in (1, 2, 4, 5, 6, 7, 8)] == [UINT16_MAX] * 7
    assert [getattr(first, f"chan{c}_raw") for c in range(9, 19)] == [0] * 10


def valid_frame(peer: Peer, msg: Any) -> bytearray:
    return bytearray(msg.pack(peer.mav))


def test_hostile_traffic_is_dropped_and_counted(connected: Connected, make_peer: MakePeer) -> None:
    link, vehicle = connected()
    intruder = make_peer(vehicle.port, 7)
    rng = random.Random(5)
    m = vehicle.mav
    for _ in range(20):
        vehicle.raw(rng.randbytes(rng.randint(1, 300)))
    good = valid_frame(vehicle, m.attitude_encode(1, 0, 0, 0.5, 0, 0, 0))
    vehicle.raw(bytes(good[:-5]))  # truncated
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    vehicle.raw(bytes(bad_crc))
    unknown_id = (0xABCDE).to_bytes(3, "little")
    unknown = bytes([0xFD, 3, 0, 0, 0, VEHICLE, 1]) + unknown_id + b"abc\0\0"
    vehicle.raw(unknown)
    vehicle.raw(bytes(m.attitude_encode(1, 0, 0, 0.5, 0, 0, 0).pack(m, force_mavlink1=True)))
    foreign = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
    for _ in range(3):
        intruder.send(intruder.mav.manual_control_encode(VEHICLE, 0, 0, 1000, 0, 0))
        intruder.send(intruder.mav.command_long_encode(VEHICLE, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0))
        rover_heartbeat(intruder)
        vehicle.raw(bytes(foreign.manual_control_encode(VEHICLE, 0, 0, 1000, 0, 0).pack(foreign)))
    vehicle.send(m.attitude_encode(100, 0, 0, 0.0, 0, 0, 0))  # the link still works after it
    vehicle.send(m.local_position_ned_encode(110, 4.0, 0, 0, 1.0, 0, 0))
    events = poll_until(link, lambda e: bool(of_type(e, EgoSample)))
    (sample,) = of_type(events, EgoSample)
    assert sample.measurement.position == pytest.approx(4.0)
    assert not of_type(events, VehicleStatus)  # no intruder heartbeat got through
    counters = link.counters
    assert counters.foreign == {7: 3}  # another system id on the autopilot's own address
    assert counters.strangers == 9  # the intruder's own address: dropped, whatever it says
    assert counters.unknown_messages >= 1 and counters.mavlink1_dropped == 1
    assert counters.bad_data >= 22  # 20 random datagrams, the truncated frame, the bad CRC
    assert counters.received["ATTITUDE"] == 1


def test_truncated_datagram_does_not_swallow_the_next_one(connected: Connected) -> None:
    link, vehicle = connected(track_heading_deg=0.0)
    m = vehicle.mav
    frame = valid_frame(vehicle, m.local_position_ned_encode(5, 1.0, 0, 0, 0, 0, 0))
    vehicle.raw(bytes(frame[:10]))
    vehicle.send(m.local_position_ned_encode(6, 2.0, 0, 0, 0, 0, 0))
    events = poll_until(link, lambda e: bool(of_type(e, EgoSample)))
    assert [s.measurement.position for s in of_type(events, EgoSample)] == [pytest.approx(2.0)]


def test_unknown_message_ids_are_counted_not_decoded(connected: Connected) -> None:
    link, vehicle = connected()
    unknown_id = (0xABCDE).to_bytes(3, "little")
    for seq in range(2):
        vehicle.raw(bytes([0xFD, 3, 0, 0, seq, VEHICLE, 1]) + unknown_id + b"abc\0\0")
    rover_heartbeat(vehicle)
    events = poll_until(link, lambda e: bool(of_type(e, VehicleStatus)))
    assert len(events) == 1 and link.counters.unknown_messages == 2
    assert link.counters.bad_data == 0


def test_tcp_stream_keeps_frames_split_across_reads() -> None:
    port = free_port(socket.SOCK_STREAM)  # a TCP listener cannot report its port
    settings = MavlinkSettings(
        endpoint=f"tcpin:127.0.0.1:{port}", vehicle_system=VEHICLE, track_heading_deg=0.0
    )
    with VehicleLink.open(settings) as link, socket.create_connection(("127.0.0.1", port)) as s:
        mav = mavlink.MAVLink(None, srcSystem=VEHICLE, srcComponent=1)
        frame = mav.local_position_ned_encode(7, 3.5, 0, 0, 0.5, 0, 0).pack(mav)
        poll_until(link, lambda e: True, timeout=0.05)  # accept the connection
        s.sendall(frame[:9])
        assert poll_until(link, lambda e: bool(e), timeout=0.1) == []
        s.sendall(frame[9:])
        events = poll_until(link, lambda e: bool(e))
        assert [e.measurement.position for e in of_type(events, EgoSample)] == [pytest.approx(3.5)]
        assert link.counters.bad_data == 0


def test_a_datagram_of_a_thousand_frames_is_read_only_up_to_the_limit(connected: Connected) -> None:
    link, vehicle = connected(track_heading_deg=0.0)
    m = vehicle.mav
    vehicle.raw(
        b"".join(
            valid_frame(vehicle, m.local_position_ned_encode(i, 1.0, 0, 0, 0, 0, 0)) for i in range(1000)
        )
    )
    events = poll_until(link, lambda e: bool(e))
    assert len(of_type(events, EgoSample)) == wire.FRAMES_PER_DATAGRAM
    assert link.counters.bad_data == 1  # the unread tail, dropped as a partial frame is
    vehicle.send(m.local_position_ned_encode(2000, 2.0, 0, 0, 0, 0, 0))
    events = poll_until(link, lambda e: bool(of_type(e, EgoSample)))
    assert [s.measurement.position for s in of_type(events, EgoSample)] == [pytest.approx(2.0)]


def test_a_flood_of_junk_does_not_hold_poll(connected: Connected) -> None:
    link, vehicle = connected()
    for _ in range(100):
        vehicle.raw(b"\x01\x02\x03junk")  # on loopback each is queued before sendto returns
    link.wait_readable(2.0)
    assert link.poll(max_messages=20) == []
    assert link.counters.bad_data == 20  # bounded reads this time ...
    poll_until(link, lambda e: link.counters.bad_data >= 100)
    assert link.counters.bad_data == 100  # ... the rest on later polls
