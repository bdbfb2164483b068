"""A ground station that goes away stops costing the SITL work: nothing encoded for it, and
released after its silence; a forged refusal cannot hand its link to a stranger."""

from __future__ import annotations

import logging
import socket
from collections.abc import Iterator

import pytest
from sitl_helpers import Running, announce, mavutil, until, wait_for

from sitl.links import Link
from sitl.lockstep_client import LockstepClient
from smlc_rover.mavlink.udp import Address, PinnedUdp
from smlc_rover.spin_wait import select_readable


def _closed_port() -> Address:
    """A loopback address nobody listens on (bound, then closed)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()


def _address(conn: mavutil.mavfile) -> Address:
    """Where a pymavlink peer on loopback sends from, as the SITL sees it."""
    return "127.0.0.1", conn.port.getsockname()[1]


def _sequences(link: Link) -> dict[int, int]:
    """Each system's next sequence number on `link`: unchanged while nothing is encoded."""
    return {sysid: encoder.seq for sysid, encoder in link.encoders.items()}


def _gcs(link: Link) -> Address | None:
    """The ground station `link` is pinned to, if any."""
    assert link.pins is not None
    return link.pins.addresses["gcs"]


def _step(controller: LockstepClient) -> float:
    """Acknowledge the controller's period and wait for the next batch; its time [s]."""
    controller.acknowledge()
    return controller.next_period().t


def _start_two_links(start_sitl, *overrides: str) -> Running:
    """A lockstep SITL with a ground station's link first and its controller's second, as
    the demo runs it."""
    return start_sitl(
        'link.mavlink=["udpin:127.0.0.1:0", "udpin:127.0.0.1:0"]',
        "clock.lockstep=true",
        "clock.lockstep_link=1",
        *overrides,
    )


def _controller(running: Running) -> LockstepClient:
    """A lockstep controller on the second link, connected (it has heard the vehicle)."""
    controller = LockstepClient(f"udpout:127.0.0.1:{running.endpoint.links[1].local_port}", spin_us=0.0)
    controller.connect()
    return controller


@pytest.fixture
def lockstep_with_gcs_link(start_sitl) -> Iterator[tuple[Running, LockstepClient]]:
    """`_start_two_links` with its controller at t = 0: the test decides when a period ends
    (and no silence on the wall clock releases a ground station meanwhile)."""
    running = _start_two_links(start_sitl, "link.peer_release_timeout=3600")
    controller = _controller(running)
    try:
        assert controller.next_period().t == 0.0
        yield running, controller
    finally:
        controller.close()


def test_a_ground_station_that_closes_its_port_is_muted_not_replaced_and_resumes_when_it_speaks(
    lockstep_with_gcs_link: tuple[Running, LockstepClient], caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.INFO, logger="sitl")
    running, controller = lockstep_with_gcs_link
    link = running.endpoint.links[0]
    first = running.client()
    assert until(lambda: _gcs(link) == _address(first))  # proved itself
    _step(controller)
    wait_for(first, "LOCAL_POSITION_NED")  # streamed to
    second = running.client()  # a stranger while the first is pinned: dropped, on another port
    assert until(lambda: link.strangers_total >= 1)
    gone = _address(first)
    first.close()
    t = _step(controller)  # this period's batch goes to the closed port
    assert until(lambda: link.conn.destination is None)
    assert running.endpoint.t == t  # muted in the first period after the close
    sequences, skipped, unsent = _sequences(link), link.unaddressed, link.conn.unsent
    for _ in range(3):
        _step(controller)
    assert _sequences(link) == sequences and link.conn.unsent == unsent  # nothing encoded, written
    assert link.unaddressed > skipped
    muted = [r.getMessage() for r in caplog.records if "closed its port: not streamed" in r.getMessage()]
    assert len(muted) == 1 and f"{gone[0]}:{gone[1]}" in muted[0]
    strangers = link.strangers_total  # before: the SITL's thread may count it at once
    announce(second)  # a refusal (forgeable: red team) hands the link to no stranger
    assert until(lambda: link.strangers_total > strangers) and _gcs(link) == gone
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as back:  # the station, back on its port
        back.bind(gone)
        encoder = mavutil.mavlink.MAVLink(None, 255, 190)
        heartbeat = encoder.heartbeat_encode(
            mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0
        )
        back.sendto(heartbeat.pack(encoder), ("127.0.0.1", link.local_port))
        assert until(lambda: link.conn.destination == gone)
        _step(controller)
        assert select_readable([back.fileno()], 5.0) == [back.fileno()]  # streamed to again
    second.close()


def test_a_silent_ground_station_is_released_though_nothing_reaches_its_link(start_sitl) -> None:
    """Its socket open (no refusal) and the SITL's socket never readable: released by time."""
    running = start_sitl("link.peer_release_timeout=1")
    link = running.endpoint.links[0]
    gcs = running.client()
    try:
        wait_for(gcs, "LOCAL_POSITION_NED")  # proved itself and streamed to (within its second)
        assert until(lambda: _gcs(link) is None, timeout=5.0)
        sequences, t = _sequences(link), running.endpoint.t
        assert until(lambda: running.endpoint.t >= t + 0.05)
        assert _sequences(link) == sequences and link.unaddressed > 0
    finally:
        gcs.close()


def test_only_a_socket_that_asks_hears_its_destination_refuse_and_is_not_left_readable() -> None:
    """The service's sockets (not asking) are told nothing, as before; an error about an
    address that is no longer the destination is no refusal."""
    asking = PinnedUdp("127.0.0.1", 0, True, 1, 1, report_refused=True)
    service = PinnedUdp("127.0.0.1", 0, True, 1, 1)
    try:
        for conn in (service, asking):
            conn.destination = _closed_port()
            conn.write(b"x")
        assert select_readable([asking.fd], 5.0) == [asking.fd]
        with pytest.raises(ConnectionRefusedError):
            asking.recv()
        assert select_readable([asking.fd, service.fd], 0.0) == []  # the error queue emptied
        assert service.recv() == b""
        asking.write(b"x")
        assert select_readable([asking.fd], 5.0) == [asking.fd]
        asking.destination = None  # released meanwhile
        assert asking.recv() == b""
        assert select_readable([asking.fd], 0.0) == []
    finally:
        asking.close()
        service.close()


def test_a_link_nobody_proved_encodes_nothing_yet_resends_the_batch_to_a_late_controller(start_sitl) -> None:
    """The demo's order: the pilot starts the clock, the controller proves itself after
    period 0's batch went out; the re-sent batch reaches it, encoded only then."""
    running = _start_two_links(start_sitl, "clock.lockstep_resend=0.05")
    link = running.endpoint.links[1]
    pilot = running.client()
    wait_for(pilot, "LOCAL_POSITION_NED")  # period 0's batch is out
    assert until(lambda: link.unaddressed > 0)  # flushed after the pilot's link
    assert _sequences(link) == {1: 0, 2: 0}
    controller = _controller(running)
    try:
        assert controller.next_period().t == 0.0
        assert _step(controller) == 0.01
    finally:
        controller.close()
        pilot.close()
