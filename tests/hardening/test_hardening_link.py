"""Issue 12, the link is ours: a flood from 10 000 source ports, strangers, a second instance."""

from __future__ import annotations

import logging
import os
import re
import socket
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import closing, contextmanager
from typing import Any

import pytest
from hardening_helpers import FloodProcess, OnePortFlood
from mavlink_helpers import LEAD, Peer, mavlink
from process_helpers import Cli
from service_helpers import ScriptedVehicle, running_service, service_config, wait_for

from smlc_rover.logs import RepeatFilter
from smlc_rover.mavlink import LeadSample, LinkError, MavlinkSettings, VehicleLink
from smlc_rover.mavlink.messages import Invalid
from smlc_rover.service.loop import ControlService

FLOOD_PORTS = 10_000


def rate(vehicle: ScriptedVehicle, seconds: float) -> tuple[int, float]:
    """Commands received over the next `seconds`, and the longest gap between them."""
    start = time.monotonic()
    time.sleep(seconds)
    stamps = [c.at for c in vehicle.commands_since(start) if c.at <= start + seconds]
    gaps = [b - a for a, b in zip(stamps, stamps[1:])]
    return len(stamps), max(gaps, default=seconds)


def test_a_10000_port_flood_changes_neither_where_nor_how_often_the_throttle_goes():
    with running_service() as rig:
        assert wait_for(lambda: rig.service.state.value == "ACTIVE", 20.0)
        before, _ = rate(rig.vehicle, 1.0)
        port = rig.service.link.local_address[1]
        start = time.monotonic()
        flooder = FloodProcess(port, FLOOD_PORTS)  # an attacker's own process, not our GIL
        try:
            during, gap_during = rate(rig.vehicle, 1.0)
            assert flooder.wait_sent()
            after, gap_after = rate(rig.vehicle, 1.0)
        finally:
            answered = flooder.answered()
        assert rig.service.state.value == "ACTIVE"
        assert rig.service.counters["entered_failsafe"] == 0
        # the same rate during and after as before (100 Hz; slack for a loaded machine)
        assert during >= 0.7 * before and after >= 0.7 * before, (before, during, after)
        assert max(gap_during, gap_after) < 0.5  # the issue saw 1.72 s
        assert not answered  # nothing was ever sent to a flooder
        assert rig.service.link.peer == ("127.0.0.1", rig.vehicle.vehicle.port.getsockname()[1])
        assert rig.service.link.counters.strangers > 0
        assert time.monotonic() - start < 30


def test_a_one_port_flood_while_a_needed_peer_is_unproven_does_not_starve_the_autopilot():
    """Red team: while a peer is unproven every stranger's datagram was read and parsed; one
    port sending 1386-byte datagrams of heartbeats knocked the ACTIVE service into FAILSAFE
    and WAITING. Now strangers are read within a byte budget: the autopilot's state is still
    read every period."""
    # The lead (system 3) never speaks (the scripted lead is 2): it stays unproven, the link open.
    with running_service("mavlink.lead_system=3") as rig:
        assert wait_for(lambda: rig.service.state.value == "ACTIVE", 20.0)
        link = rig.service.link
        assert link.reads_strangers
        before, _ = rate(rig.vehicle, 1.0)
        flood = OnePortFlood(link.local_address[1], 4.0)
        try:
            during, gap = rate(rig.vehicle, 3.0)
        finally:
            sent = flood.wait(30)
        assert rig.service.counters["entered_failsafe"] == 0
        assert rig.service.counters["entered_waiting"] == 0
        assert rig.service.state.value == "ACTIVE"
        assert during >= 0.7 * 3 * before, (before, during)  # 100 Hz; slack for a loaded machine
        assert gap < 0.25, gap
        assert link.counters.strangers > sent // 2  # nearly all dropped unread
        assert link.reads_strangers  # still waiting for the lead


def test_a_lead_from_the_range_sensor_is_no_peer_the_link_closes_once_the_autopilot_proves_itself():
    """Red team: with lead.source "range" and a lead_system set (the shipped 2), the lead's
    system was still a peer to prove itself, never did, and held the link open for good."""
    with running_service('lead.source="range"', "mavlink.lead_system=3") as rig:
        link = rig.service.link
        assert wait_for(lambda: link.peer is not None, 10.0)
        assert not link.reads_strangers
        stranger = Peer(link.local_address[1], 3)  # the lead's system, from a port of its own
        try:
            strangers = link.counters.strangers
            stranger.send(stranger.mav.heartbeat_encode(10, 3, 0, 0, 4))
            assert wait_for(lambda: link.counters.strangers > strangers, 2.0)
        finally:
            stranger.close()
        assert link.counters.peers_pinned == 1  # the autopilot alone


def test_a_stranger_proving_itself_later_is_never_answered():
    link = VehicleLink.open(MavlinkSettings(endpoint="udpin:127.0.0.1:0"))
    port = link.local_address[1]
    vehicle, stranger = Peer(port, 1), Peer(port, 1)
    try:
        vehicle.send(vehicle.mav.heartbeat_encode(10, 3, 0, 0, 4))
        assert wait_for(lambda: bool(link.poll()), 2.0)
        stranger.send(stranger.mav.heartbeat_encode(10, 3, 0, 0, 4))  # valid, but too late
        assert wait_for(lambda: link.poll() == [] and link.counters.strangers == 1, 2.0)
        link.send_throttle(0.5)
        assert len(vehicle.collect("MANUAL_CONTROL")) == 1
        assert stranger.collect("MANUAL_CONTROL", timeout=0.3) == []
    finally:
        for end in (link, vehicle, stranger):
            end.close()


def test_the_udp_port_is_bound_exclusively():
    first = VehicleLink.open(MavlinkSettings(endpoint="udpin:127.0.0.1:0"))
    try:
        port = first.local_address[1]
        with pytest.raises(LinkError, match="already bound by another process"):
            VehicleLink.open(MavlinkSettings(endpoint=f"udpin:127.0.0.1:{port}"))
    finally:
        first.close()


@contextmanager
def started_service(*overrides: str) -> Iterator[ControlService]:
    """A service (telemetry off) running in a thread until the block ends; started, or the
    block does not run."""
    service = ControlService(service_config(0, "telemetry.enabled=false", *overrides))
    thread = threading.Thread(target=service.run, daemon=True)
    thread.start()
    try:
        assert service.started.wait(10), "the service did not start"
        yield service
    finally:
        service.stop()
        thread.join(timeout=5)


def test_a_second_service_for_the_vehicle_refuses_to_start_naming_the_first(tmp_path, caplog):
    checkpoint = f"checkpoint.path={str(tmp_path / 'learned.json')!r}"
    with started_service(checkpoint) as first:
        port = first.link.local_address[1]
        second = ControlService(service_config(port, checkpoint, "telemetry.enabled=false"))
        with caplog.at_level(logging.ERROR, logger="smlc_rover.service"):
            assert second.run() == 1
        assert f"already controlled by smlc-rover pid {os.getpid()} on udpin:127.0.0.1:{port}" in caplog.text
        other_vehicle = ControlService(
            service_config(port, checkpoint, "telemetry.enabled=false", "telemetry.vehicle_id=other")
        )
        caplog.clear()
        with caplog.at_level(logging.ERROR, logger="smlc_rover.service"):
            assert other_vehicle.run() == 1
        assert "already bound by another process" in caplog.text
        assert f"held by smlc-rover pid {os.getpid()}" in caplog.text


def test_two_vehicles_configured_with_one_checkpoint_refuse_to_share_it(tmp_path, caplog):
    """Two vehicles writing one checkpoint file would overwrite each other's learned state."""
    path = tmp_path / "learned.json"
    checkpoint = f"checkpoint.path={str(path)!r}"
    with started_service(checkpoint) as first:
        port = first.link.local_address[1]
        other = ControlService(
            service_config(0, checkpoint, "telemetry.enabled=false", "telemetry.vehicle_id=other")
        )
        codes: list[int] = []
        runner = threading.Thread(target=lambda: codes.append(other.run()), daemon=True)
        with caplog.at_level(logging.ERROR, logger="smlc_rover.service"):
            runner.start()
            assert wait_for(lambda: bool(codes) or other.started.is_set(), 10.0)
        other.stop()  # if it did start (the failure being tested), it must not linger
        runner.join(timeout=5)
        assert codes == [1]
        holder = f"smlc-rover pid {os.getpid()} on udpin:127.0.0.1:{port}"
        assert f"checkpoint {path} is already written by {holder}" in caplog.text
    with started_service(checkpoint, "telemetry.vehicle_id=other"):
        pass  # the first one stopped: its lock went with it


def test_a_second_smlc_rover_run_on_the_port_refuses_naming_the_first(tmp_path):
    config = tmp_path / "rover.toml"
    config.write_text('[mavlink]\nendpoint = "udpin:127.0.0.1:0"\n[telemetry]\nenabled = false\n')
    with Cli("run", "--config", config, watch="stderr") as first:
        line = first.wait_line(lambda text: "waiting for vehicle" in text, timeout=30)
        port = re.search(r"bound 127\.0\.0\.1:(\d+)", line).group(1)
        with Cli(
            "run", "--config", config, "--set", f'mavlink.endpoint="udpin:127.0.0.1:{port}"', watch="stderr"
        ) as second:
            status, lines, _ = second.finish(timeout=30)
        assert status == 1
        error = "\n".join(lines)
        assert "the port is already bound by another process" in error
        assert f"held by pid {first.proc.pid} (" in error and " run --config " in error


def test_a_missing_state_directory_warns_and_leaves_the_exclusive_bind(tmp_path, caplog):
    from smlc_rover.service.instance import lock_directory

    assert lock_directory(None, str(tmp_path / "learned.json")) == tmp_path
    with caplog.at_level(logging.WARNING, logger="smlc_rover.service.instance"):
        assert lock_directory(str(tmp_path / "missing"), None) is None
    assert "does not exist: no lock file" in caplog.text
    assert lock_directory(None, None) is None


def test_a_configured_autopilot_address_is_the_only_one_ever_answered():
    vehicle_socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle_socket.bind(("127.0.0.1", 0))
    address = f"127.0.0.1:{vehicle_socket.getsockname()[1]}"
    link = VehicleLink.open(MavlinkSettings(endpoint="udpin:127.0.0.1:0", autopilot_address=address))
    port = link.local_address[1]
    stranger = Peer(port, 1)
    mav = stranger.mav
    try:
        assert link.peer == vehicle_socket.getsockname()  # known before it says anything
        stranger.send(mav.heartbeat_encode(10, 3, 0, 0, 4))  # first, and valid: still no one
        vehicle_socket.sendto(bytes(mav.heartbeat_encode(10, 3, 0, 0, 4).pack(mav)), ("127.0.0.1", port))
        assert wait_for(lambda: link.poll() != [] or link.counters.received, 2.0)
        link.send_throttle(0.3)
        vehicle_socket.settimeout(2.0)
        assert vehicle_socket.recv(1024)  # the throttle went to the configured address
        assert stranger.collect("MANUAL_CONTROL", timeout=0.3) == []
    finally:
        for end in (link, stranger, vehicle_socket):
            end.close()


@contextmanager
def clocked_link(**settings: Any) -> Iterator[tuple[VehicleLink, list[float], Peer, Peer]]:
    """A udpin link releasing silent peers after 5 s of a clock the test sets (`now[0]`),
    and two would-be autopilots on its port; `settings` are more MavlinkSettings."""
    now = [0.0]
    link = VehicleLink.open(
        MavlinkSettings(endpoint="udpin:127.0.0.1:0", peer_release_timeout=5.0, **settings),
        clock=lambda: now[0],
    )
    first, second = Peer(link.local_address[1], 1), Peer(link.local_address[1], 1)
    try:
        yield link, now, first, second
    finally:
        for end in (link, first, second):
            end.close()


def rover_heartbeat(peer: Peer) -> None:
    """An ArduPilot rover's heartbeat (disarmed, HOLD) from `peer`."""
    peer.send(peer.mav.heartbeat_encode(10, 3, 0, 0, 4))


def test_a_silent_autopilot_is_released_and_a_restarted_one_found_again():
    with clocked_link() as (link, now, first, restarted):
        rover_heartbeat(first)
        assert wait_for(lambda: bool(link.poll()), 2.0)
        assert link.peer[1] == first.conn.port.getsockname()[1]
        now[0] = 6.0  # silent for longer than peer_release_timeout
        link.poll()
        assert link.peer is None and link.counters.peers_released == 1
        rover_heartbeat(restarted)
        assert wait_for(lambda: bool(link.poll()), 2.0)
        assert link.peer[1] == restarted.conn.port.getsockname()[1]


def test_a_released_autopilots_heading_is_never_used_for_the_next_one():
    """What the decoder learnt from a released autopilot (yaw, boot time) is gone: the next
    one's first position, before its own ATTITUDE, has no heading (not one 9000 s old)."""
    invalid: list[Invalid] = []
    with clocked_link() as (link, now, first, restarted):

        def reasons() -> list[str]:
            """Why the positions polled so far were invalid."""
            invalid.extend(e for e in link.poll() if isinstance(e, Invalid))
            return [e.reason for e in invalid]

        rover_heartbeat(first)
        first.send(first.mav.attitude_encode(9_000_000, 0, 0, 0.3, 0, 0, 0))
        assert wait_for(lambda: not reasons() and link.counters.received.get("ATTITUDE") == 1, 2.0)
        now[0] = 6.0  # silent for longer than peer_release_timeout
        link.poll()
        assert link.peer is None
        rover_heartbeat(restarted)
        restarted.send(restarted.mav.local_position_ned_encode(2_000, 1.0, 0, 0, 0, 0, 0))
        assert wait_for(lambda: bool(reasons()), 2.0)
        assert reasons() == ["no heading yet (no ATTITUDE received)"]


def test_a_stalled_service_does_not_release_an_autopilot_whose_datagrams_are_waiting():
    """Silence is judged after reading the socket: a loop stalled past peer_release_timeout
    (SIGSTOP, a slow disk) finds the autopilot's datagrams queued and keeps it pinned, and a
    stranger that spoke meanwhile is dropped, not pinned in its place."""
    with clocked_link() as (link, now, autopilot, stranger):
        rover_heartbeat(autopilot)
        assert wait_for(lambda: bool(link.poll()), 2.0)
        pinned = link.peer
        rover_heartbeat(stranger)
        rover_heartbeat(autopilot)
        now[0] = 11.0  # the loop comes back after a stall longer than peer_release_timeout
        assert wait_for(lambda: bool(link.poll()), 2.0)
        assert link.peer == pinned and link.counters.peers_released == 0
        assert link.counters.strangers == 1


def routed_lead(autopilot: Peer) -> None:
    """A lead position from `autopilot`'s socket, as an autopilot routes the lead's messages."""
    lead = mavlink.MAVLink(None, srcSystem=LEAD, srcComponent=1)
    autopilot.raw(bytes(lead.local_position_ned_encode(1_000, 0.0, 20.0, 0, 0, 2.0, 0).pack(lead)))


def exchange(link: VehicleLink, send: Callable[[], None]) -> list[Any]:
    """The events of what `send` sends, polled until some come or it is counted a stranger's."""
    strangers, events = link.counters.strangers, []

    def done() -> bool:
        events.extend(link.poll())
        return bool(events) or link.counters.strangers > strangers

    send()
    assert wait_for(done, 2.0)
    return events


def lead_taken(link: VehicleLink, send: Callable[[], None]) -> bool:
    """Whether what `send` sends is taken in as the lead's."""
    return any(isinstance(e, LeadSample) for e in exchange(link, send))


LEAD_LINK = {"lead_system": LEAD, "track_heading_deg": 0.0}


def test_an_autopilot_back_after_a_stranger_took_the_vehicle_is_never_pinned_as_the_lead(caplog):
    """Red team: the autopilot silent past peer_release_timeout, a stranger proved itself the
    vehicle, and the autopilot back, routing the lead, was pinned as the lead. Its lead is
    refused (a stranger's, one line per address), and the lead's own address is still free."""
    with (
        clocked_link(**LEAD_LINK) as (link, now, autopilot, stranger),
        closing(Peer(link.local_address[1], LEAD)) as lead,
    ):
        rover_heartbeat(autopilot)
        assert lead_taken(link, lambda: routed_lead(autopilot))  # routed: the lead's pin is its own
        now[0] = 6.0  # both silent for longer than peer_release_timeout
        link.poll()
        assert link.peer is None and link.counters.peers_released == 2
        assert exchange(link, lambda: rover_heartbeat(stranger))
        with caplog.at_level(logging.WARNING, logger="smlc_rover.mavlink.link"):
            strangers = link.counters.strangers
            for _ in range(3):
                assert not lead_taken(link, lambda: routed_lead(autopilot))
        assert link.counters.strangers == strangers + 3
        port = autopilot.conn.port.getsockname()[1]
        refusals = [r for r in caplog.records if "not the lead" in r.msg]
        assert len(refusals) == 3 and all(f"{port})" in r.repeat_key for r in refusals)  # its own kind
        repeat = RepeatFilter(10.0, clock=lambda: now[0])  # the journal's rate limit
        assert [r.getMessage() for r in refusals if repeat.filter(r)] == [
            f"MAVLink lead refused at 127.0.0.1:{port}: the vehicle's system speaks from there, "
            "an autopilot is not the lead"
        ]
        assert lead_taken(
            link, lambda: lead.send(lead.mav.local_position_ned_encode(2_000, 0, 21.0, 0, 0, 2.0, 0))
        )
        assert link.counters.peers_pinned == 4  # the autopilot and its lead, the stranger, the lead


def test_an_autopilot_pinned_as_the_lead_is_released_once_it_speaks_as_the_vehicle():
    """The other order: a stranger proves itself first, and the autopilot's first datagram is a
    routed lead position, pinned as the lead's (nothing says otherwise yet). Its heartbeat
    releases that pin, its lead is refused from then on, and once the stranger is released
    the autopilot proves itself and its routed lead is the lead's again."""
    with clocked_link(**LEAD_LINK) as (link, now, autopilot, stranger):
        assert exchange(link, lambda: rover_heartbeat(stranger))
        assert lead_taken(link, lambda: routed_lead(autopilot))
        now[0] = 3.0
        assert exchange(link, lambda: rover_heartbeat(autopilot)) == []  # the vehicle is the stranger's
        assert link.counters.peers_released == 1  # the lead's pin at the autopilot's address
        assert not lead_taken(link, lambda: routed_lead(autopilot))
        now[0] = 6.0  # the stranger silent for longer than peer_release_timeout
        link.poll()
        assert link.peer is None
        assert exchange(link, lambda: rover_heartbeat(autopilot))
        assert link.peer[1] == autopilot.conn.port.getsockname()[1]
        assert lead_taken(link, lambda: routed_lead(autopilot))
