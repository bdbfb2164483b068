"""smlc-sitl as ArduPilot SITL's JSON physics backend, against a peer that plays ArduPilot's side."""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys
import time

import pytest
from ardupilot_peer import ArduPilotPeer

import sitl  # noqa: F401  (selects MAVLink 2: must come before pymavlink)

# isort: split
from pymavlink import mavutil

from sitl import cli
from sitl.ardupilot_json import MAGIC_16, MAGIC_32, PacketError, decode_servo
from sitl.config import SitlConfig, load_config
from sitl.mavlink_out import GRAVITY
from smlc_rover.world.plant import LongitudinalVehicle
from smlc_rover.world.scenarios import get_scenario

mavlink = mavutil.mavlink
RATE = 400
DT = 1.0 / RATE
FULL, NEUTRAL = {3: 2000}, {3: 1500}


def reference(throttles: list[float], config: SitlConfig | None = None) -> list[tuple]:
    """The plant's states after each frame, stepped directly with smlc_rover.world.plant."""
    config = config or SitlConfig()
    vehicle = config.vehicle
    plant = LongitudinalVehicle(vehicle, (0.0, 0.0, 0.0))
    states = []
    for k, throttle in enumerate(throttles):
        plant.advance(throttle * vehicle.u_max, k * DT, DT, config.disturbance, vehicle.substeps)
        states.append(plant.state)
    return states


def assert_state(reply, state: tuple, timestamp: float) -> None:
    """The reply carries this ego state (along a northbound track) at this physics time."""
    x, v, a = state
    assert reply["timestamp"] == pytest.approx(timestamp, abs=1e-12)
    assert reply["position"] == pytest.approx([x, 0.0, 0.0], abs=1e-12)
    assert reply["velocity"] == pytest.approx([v, 0.0, 0.0], abs=1e-12)
    assert reply["accel_body"] == pytest.approx([a, 0.0, -GRAVITY], abs=1e-12)


@pytest.fixture
def peer(request):
    peers = []

    def make(backend, **kw) -> ArduPilotPeer:
        peers.append(ArduPilotPeer(backend.local_port, rate=kw.pop("rate", RATE), **kw))
        return peers[-1]

    yield make
    for p in peers:
        p.close()


def test_replies_are_what_ardupilot_parses_one_per_frame(start_json, peer) -> None:
    ap = peer(start_json())
    replies = ap.drive(range(200), NEUTRAL)
    for k, reply in enumerate(replies, start=1):
        assert reply["timestamp"] == pytest.approx(k * DT, abs=1e-12)
        assert reply["gyro"] == [0.0, 0.0, 0.0]
        assert reply["quaternion"] == [1.0, 0.0, 0.0, 0.0]
        assert reply["attitude"] == [0.0, 0.0, 0.0]
        assert reply["rc_1"] == reply["rc_3"] == 1500.0
    assert ap.silent(), "more than one reply per frame"


def test_full_throttle_accelerates_and_neutral_coasts_as_the_plant(start_json, peer) -> None:
    ap = peer(start_json())
    throttles = [1.0] * 120 + [0.0] * 120
    expected = reference(throttles)
    replies = ap.drive(range(120), FULL) + ap.drive(range(120, 240), NEUTRAL)
    for k, (reply, state) in enumerate(zip(replies, expected, strict=True), start=1):
        assert_state(reply, state, k * DT)
    driven, coasting = replies[119]["accel_body"][0], replies[-1]["accel_body"][0]
    assert driven > 1.0 and coasting < 0.3, (driven, coasting)


def test_undriven_channel_and_reverse_pwm(start_json, peer) -> None:
    ap = peer(start_json())
    replies = ap.drive(range(40), {3: 0}) + ap.drive(range(40, 80), {3: 1000})
    expected = reference([0.0] * 40 + [-1.0] * 40)
    for k, (reply, state) in enumerate(zip(replies, expected, strict=True), start=1):
        assert_state(reply, state, k * DT)


def test_heading_rotates_position_velocity_and_attitude(start_json, peer) -> None:
    ap = peer(start_json("home.heading=90"))
    replies = ap.drive(range(80), FULL)
    x, v, a = reference([1.0] * 80)[-1]
    last = replies[-1]
    assert last["position"] == pytest.approx([0.0, x, 0.0], abs=1e-12)
    assert last["velocity"] == pytest.approx([0.0, v, 0.0], abs=1e-12)
    assert last["accel_body"] == pytest.approx([a, 0.0, -GRAVITY], abs=1e-12)
    half = math.sqrt(0.5)
    assert last["quaternion"] == pytest.approx([half, 0.0, 0.0, half])
    assert last["attitude"] == pytest.approx([0.0, 0.0, math.pi / 2])


def test_frame_count_reset_restarts_the_plant(start_json, peer) -> None:
    backend = start_json()
    ap = peer(backend)
    moving = ap.drive(range(100), FULL)[-1]
    restarted = ap.exchange(0, FULL)
    assert moving["velocity"][0] > 0.2
    assert_state(restarted, reference([1.0])[0], DT)
    assert backend.session.counters.restarts == 1
    other = peer(backend)  # ArduPilot restarted on a new port: a new session too
    assert_state(other.exchange(7, FULL), reference([1.0])[0], DT)
    assert backend.session.counters.restarts == 2


def test_duplicate_frame_is_answered_without_stepping(start_json, peer) -> None:
    backend = start_json()
    ap = peer(backend)
    last = ap.drive(range(10), FULL)[-1]
    again = ap.exchange(9, FULL)
    assert again.raw == last.raw
    assert ap.exchange(10, FULL)["timestamp"] == pytest.approx(11 * DT)
    assert backend.session.counters.duplicates == 1


def test_lost_frames_are_stepped(start_json, peer) -> None:
    backend = start_json()
    ap = peer(backend)
    ap.drive(range(2), FULL)
    after_gap = ap.exchange(5, FULL)  # frame 0 was step 1: frame 5 is step 6
    assert_state(after_gap, reference([1.0] * 6)[-1], 6 * DT)
    assert backend.session.counters.lost == 3


@pytest.mark.parametrize("channels", [16, 32])
def test_16_and_32_channel_frames(start_json, peer, channels) -> None:
    ap = peer(start_json(), channels=channels)
    replies = ap.drive(range(60), FULL)
    for k, (reply, state) in enumerate(zip(replies, reference([1.0] * 60), strict=True), start=1):
        assert_state(reply, state, k * DT)


def test_throttle_on_a_channel_only_32_channel_frames_carry(start_json, peer) -> None:
    backend = start_json("ardupilot.throttle_channel=20")
    wide = peer(backend, channels=32)
    assert_state(wide.drive(range(30), {20: 2000})[-1], reference([1.0] * 30)[-1], 30 * DT)
    narrow = peer(backend)  # a 16-channel ArduPilot: no channel 20, so no throttle
    assert_state(narrow.drive(range(30), {3: 2000})[-1], reference([0.0] * 30)[-1], 30 * DT)
    assert backend.session.counters.no_throttle_channel == 30


def test_malformed_and_foreign_packets_are_ignored_and_counted(start_json, peer) -> None:
    backend = start_json()
    ap = peer(backend)
    good = ap.frame(0, FULL)
    heartbeat = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mavlink.MAVLink(None))
    foreign = [b"", b"\x01", b"\x00\x00" + good[2:], heartbeat, b'{"timestamp":1}\n', b"\xff" * 40]
    malformed = [
        good[:-1],
        good + b"\x00",
        MAGIC_32.to_bytes(2, "little") + good[2:],
        good[:2] + b"\x00\x00" + good[4:],
    ]
    for datagram in foreign + malformed:
        ap.send_raw(datagram)
        assert ap.silent(0.05), f"answered {datagram!r}"
    counters = backend.session.counters
    assert (counters.foreign, counters.malformed, counters.frames) == (6, 4, 0)
    assert_state(ap.exchange(0, FULL), reference([1.0])[0], DT)


def test_codec_rejects_with_the_reason() -> None:
    with pytest.raises(PacketError, match="magic 1 is not"):
        decode_servo(b"\x01\x00" + bytes(38))
    with pytest.raises(PacketError, match="needs 72 bytes") as err:
        decode_servo(MAGIC_32.to_bytes(2, "little") + bytes(38))
    assert err.value.kind == "malformed"
    frame = decode_servo(MAGIC_16.to_bytes(2, "little") + (50).to_bytes(2, "little") + bytes(36))
    assert (frame.frame_rate, frame.frame_count, len(frame.pwm)) == (50, 0, 16)


def test_scenario_waits_for_the_throttle_then_starts_at_t0(start_json, peer) -> None:
    backend = start_json('ardupilot.start="throttle"', "ardupilot.start_timeout=0", 'scenario="stop-and-go"')
    ap = peer(backend)
    gap0 = get_scenario("stop-and-go").make_lead().state(0.0)[0]
    held = ap.drive(range(100), NEUTRAL)
    for k, reply in enumerate(held, start=1):
        assert reply["timestamp"] == pytest.approx(k * DT)
        assert reply["position"] == [0.0, 0.0, 0.0] and reply["velocity"] == [0.0, 0.0, 0.0]
        assert reply["accel_body"] == [0.0, 0.0, -GRAVITY]
        assert reply["rng_1"] == pytest.approx(gap0)
    assert not backend.session.started
    moving = ap.drive(range(100, 140), FULL)
    expected = reference([1.0] * 40)
    for k, (reply, state) in enumerate(zip(moving, expected, strict=True), start=101):
        assert_state(reply, state, k * DT)
        assert reply["rng_1"] == pytest.approx(gap0 - state[0], abs=1e-9)


def test_a_held_scenario_starts_after_the_timeout(start_json, peer) -> None:
    backend = start_json('ardupilot.start="throttle"', "ardupilot.start_timeout=0.1")
    replies = peer(backend).drive(range(60), NEUTRAL)
    expected = reference([0.0] * 21)  # frame 40 (0.1 s) starts it, coasting from rest
    assert replies[38]["position"] == [0.0, 0.0, 0.0]
    for reply, state in zip(replies[39:], expected, strict=True):
        assert reply["position"][0] == pytest.approx(state[0], abs=1e-12)
    assert backend.session.started


def test_rangefinder_reads_the_gap_and_max_plus_one_when_blind(start_json, peer) -> None:
    backend = start_json("faults.lead_dropouts=[[0.1, 0.2]]", "sensor.range_max=30")
    replies = peer(backend).drive(range(100), NEUTRAL)
    states = reference([0.0] * 100)
    lead = get_scenario("paper-acc").make_lead()
    for k, (reply, state) in enumerate(zip(replies, states, strict=True), start=1):
        if 0.1 <= k * DT < 0.2:
            assert reply["rng_1"] == 31.0
        else:
            assert reply["rng_1"] == pytest.approx(lead.state(k * DT)[0] - state[0], abs=1e-12)


def test_lead_keeps_its_own_mavlink_system(start_json, peer) -> None:
    backend = start_json('ardupilot.lead_links=["udpin:127.0.0.1:0"]')
    conn = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{backend.endpoint.links[0].local_port}", source_system=255, source_component=190
    )
    try:
        conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        deadline = time.monotonic() + 5  # the backend reads its lead links between frames
        while not backend.endpoint.links[0].heard and time.monotonic() < deadline:
            time.sleep(0.005)
        assert backend.endpoint.links[0].heard
        ap = peer(backend)
        ap.drive(range(120), FULL)
        conn.mav.command_long_send(
            2,
            1,
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
            0,
            mavlink.MAVLINK_MSG_ID_FOLLOW_TARGET,
            100_000,
            0,
            0,
            0,
            0,
            0,
        )
        ap.drive(range(120, 200), FULL)
        seen: dict[tuple[int, str], object] = {}
        while (msg := conn.recv_match(blocking=True, timeout=0.3)) is not None:
            seen[(msg.get_srcSystem(), msg.get_type())] = msg
    finally:
        conn.close()
    assert {sysid for sysid, _ in seen} == {2}, "only the lead speaks on its link"
    assert {(2, "HEARTBEAT"), (2, "LOCAL_POSITION_NED"), (2, "FOLLOW_TARGET")} <= set(seen)
    ack = seen[(2, "COMMAND_ACK")]
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    last = seen[(2, "LOCAL_POSITION_NED")]
    lead = get_scenario("paper-acc").make_lead()
    assert last.x == pytest.approx(lead.state(last.time_boot_ms * 1e-3)[0], abs=1e-3)


def test_cli_options_and_errors(capsys) -> None:
    assert (
        cli.main(["--ardupilot-json", "--port", "9100", "--mavlink", "udpin:127.0.0.1:1", "--print-config"])
        == 0
    )
    printed = json.loads(capsys.readouterr().out)
    assert printed["ardupilot"]["lead_links"] == ["udpin:127.0.0.1:1"]
    assert printed["ardupilot"]["port"] == 9100 and printed["ardupilot"]["enabled"] is True
    assert tuple(printed["link"]["mavlink"]) == load_config(None, []).link.mavlink
    assert cli.main(["--ardupilot-json", "--lockstep"]) == 2
    assert "clock: ArduPilot paces" in capsys.readouterr().err
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        port = busy.getsockname()[1]
        assert cli.main(["--ardupilot-json", "--port", str(port), "--mavlink", "udpin:127.0.0.1:0"]) == 2
    assert f"ardupilot.port: cannot listen on udp 127.0.0.1:{port}" in capsys.readouterr().err


def test_command_runs_and_stops_after_the_duration() -> None:
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sitl",
            "--ardupilot-json",
            "--port",
            "0",
            "--quiet",
            "--ready",
            "--mavlink",
            "udpin:127.0.0.1:0",
            "--duration",
            "0.25",
            "--set",
            'ardupilot.start="immediately"',
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    ready = proc.stdout.readline().split()  # READY udpin:127.0.0.1:JSONPORT udpin:...
    assert ready[:1] == ["READY"], proc.stderr.read()
    ap = ArduPilotPeer(int(ready[1].rsplit(":", 1)[1]), rate=RATE)
    try:
        ap.send_raw(ap.frame(0, FULL))
        ap.receive(5.0)
        replies = ap.drive(range(1, 100), FULL)
        assert replies[-1]["timestamp"] == pytest.approx(100 * DT)
        assert proc.wait(timeout=10) == 0, proc.stderr.read()
    finally:
        ap.close()
        if proc.poll() is None:
            proc.kill()


def test_each_frame_steps_by_its_own_rate_as_ardupilot_moves_it(start_json, peer) -> None:
    """ArduPilot starts at 1200 Hz and moves 1 Hz per frame toward SIM_RATE_HZ: follow it."""
    backend = start_json()
    ap = peer(backend, rate=1200)
    rates = [1200 - k for k in range(300)]
    config = SitlConfig()
    plant = LongitudinalVehicle(config.vehicle, (0.0, 0.0, 0.0))
    t = 0.0
    for count, rate in enumerate(rates):
        reply = ap.exchange(count, FULL, rate=rate)
        dt = 1.0 / rate
        plant.advance(config.vehicle.u_max, t, dt, config.disturbance, config.vehicle.substeps)
        t += dt
        assert reply["timestamp"] == pytest.approx(t, abs=1e-9)
        assert reply["position"][0] == pytest.approx(plant.state[0], abs=1e-9)
    assert backend.session.counters.rate_changes == len(rates) - 1


def test_the_held_lead_stands_still_at_its_start(start_json, peer) -> None:
    """A held lead that reported its start speed would be extrapolated ahead by estimators."""
    backend = start_json('ardupilot.start="throttle"', "ardupilot.start_timeout=0")
    peer(backend).drive(range(20), NEUTRAL)
    held = backend.session.world.sample.lead
    assert held == (get_scenario("paper-acc").make_lead().state(0.0)[0], 0.0, 0.0)


def test_the_lead_keeps_one_clock_across_the_scenarios_start(start_json, peer) -> None:
    """Stamped on physics time, a held lead does not go back in time when the scenario starts
    (a service would take it for a new lead appearing at the standstill distance)."""
    backend = start_json(
        'ardupilot.lead_links=["udpin:127.0.0.1:0"]',
        'ardupilot.start="throttle"',
        "ardupilot.start_timeout=0",
    )
    conn = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{backend.endpoint.links[0].local_port}", source_system=255, source_component=190
    )
    stamps: list[tuple[int, float]] = []
    try:
        conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        deadline = time.monotonic() + 5
        while not backend.endpoint.links[0].heard and time.monotonic() < deadline:
            time.sleep(0.005)
        ap = peer(backend)
        for count, pwm in enumerate([NEUTRAL] * 100 + [FULL] * 100):
            ap.exchange(count, pwm)
            while msg := conn.recv_match(type="LOCAL_POSITION_NED", blocking=False):
                stamps.append((msg.time_boot_ms, msg.x))
    finally:
        conn.close()
    assert backend.session.started and len(stamps) > 30
    times = [ms for ms, _ in stamps]
    assert times == sorted(times) and times[-1] == pytest.approx(200 * DT * 1000, abs=11)
