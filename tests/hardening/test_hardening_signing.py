"""Issue 12, MAVLink 2 signing end to end: the service and the SITL with one key-file format
(the service's file in hex, the SITL's raw); a key mismatch keeps the service WAITING; a
forged datagram locks neither out; a service started over a minute after the SITL connects."""

from __future__ import annotations

import socket
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
from service_helpers import service_config, wait_for
from signing_helpers import FORGED_LINK_IDS, GENUINE_LINK_ID, forged_datagram
from sitl_helpers import announce, arm_manual, mavutil, until

from smlc_rover.ports import free_port
from smlc_rover.service.loop import ControlService

KEY = bytes(range(100, 132))


@pytest.fixture
def signed_service(tmp_path: Path) -> Iterator[ControlService]:
    """The service on a free loopback port, signing with KEY written as 64 hex digits."""
    key_file = tmp_path / "service.key"
    key_file.write_text(KEY.hex() + "\n")
    service = ControlService(
        service_config(0, f"mavlink.signing_key_file={str(key_file)!r}", "telemetry.enabled=false")
    )
    thread = threading.Thread(target=service.run, daemon=True)
    thread.start()
    assert service.started.wait(10)
    yield service
    service.stop()
    thread.join(timeout=5)


@pytest.mark.parametrize("sitl_key, accepted", [(KEY, True), (bytes(32), False)])
def test_signed_service_and_sitl_talk_only_with_the_same_key(
    tmp_path, start_sitl, signed_service, sitl_key, accepted
):
    key_file = tmp_path / "sitl.key"
    key_file.write_bytes(sitl_key)  # the same key as 32 raw bytes
    port = signed_service.link.local_address[1]
    running = start_sitl(f'link.mavlink=["udpout:127.0.0.1:{port}"]', f"link.signing_key={str(key_file)!r}")
    link = signed_service.link
    if accepted:  # the vehicle's signed heartbeat, then its signed answers to our rate requests
        assert wait_for(lambda: signed_service.state.value == "STANDBY", 10.0)
        assert wait_for(lambda: signed_service.counters["intervals_accepted"] >= 1, 10.0)
        assert link.counters.signing_rejected == 0
        assert running.endpoint.counters.bad_total() == 0
    else:
        assert wait_for(lambda: link.counters.signing_rejected >= 20, 10.0)
        assert signed_service.state.value == "WAITING" and link.peer is None


def sitl_key(tmp_path: Path) -> str:
    """The SITL's override for KEY, written as 32 raw bytes."""
    key_file = tmp_path / "sitl.key"
    key_file.write_bytes(KEY)
    return f"link.signing_key={str(key_file)!r}"


def signed_gcs(port: int, key: bytes = KEY) -> mavutil.mavfile:
    """A signed ground station (255/190) on the SITL's listening link that has announced itself."""
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
    gcs.setup_signing(key, sign_outgoing=True, link_id=GENUINE_LINK_ID)
    announce(gcs)
    return gcs


def test_a_forged_datagram_locks_neither_the_service_nor_the_sitl_out(tmp_path, start_sitl, signed_service):
    port = signed_service.link.local_address[1]
    link = signed_service.link
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:  # the vehicle's streams forged to the service before the vehicle speaks
        stranger.sendto(forged_datagram(1), ("127.0.0.1", port))
        assert wait_for(lambda: link.counters.signing_rejected >= FORGED_LINK_IDS, 10.0)
        links = f'link.mavlink=["udpin:127.0.0.1:0", "udpout:127.0.0.1:{port}"]'
        running = start_sitl(links, sitl_key(tmp_path))
        ep = running.endpoint
        # and the ground station's streams forged to the SITL before the ground station speaks
        stranger.sendto(forged_datagram(255, 190), ("127.0.0.1", running.port))
        assert until(lambda: ep.counters.bad_signature >= FORGED_LINK_IDS)
    finally:
        stranger.close()
    gcs = signed_gcs(running.port)
    try:
        arm_manual(gcs)
        assert wait_for(lambda: signed_service.state.value == "ACTIVE", 20.0)
        assert until(lambda: ep.autopilot.override is not None)  # the service's signed throttle
        assert link.counters.signing_rejected == FORGED_LINK_IDS
        assert ep.counters.bad_signature == FORGED_LINK_IDS
    finally:
        gcs.close()


@pytest.mark.parametrize("service_endpoint", ["udpin", "udpout"])
def test_a_service_started_more_than_a_minute_after_the_sitl_connects(
    tmp_path, start_sitl, wall_clock, service_endpoint
):
    service_port = free_port()
    to_service = "udpin:127.0.0.1:0" if service_endpoint == "udpout" else f"udpout:127.0.0.1:{service_port}"
    running = start_sitl(f'link.mavlink=["udpin:127.0.0.1:0", "{to_service}"]', sitl_key(tmp_path))
    gcs = signed_gcs(running.port)
    try:
        arm_manual(gcs)  # the vehicle running, armed in MANUAL, streaming signed ...
        wall_clock.offset += 75.0  # ... for 75 s before the service starts
        endpoint = f"udpout:127.0.0.1:{running.endpoint.links[1].local_port}"
        if service_endpoint == "udpin":
            endpoint = f"udpin:127.0.0.1:{service_port}"
        (tmp_path / "service.key").write_bytes(KEY)
        service_key = f"mavlink.signing_key_file={str(tmp_path / 'service.key')!r}"
        config = service_config(0, f"mavlink.endpoint={endpoint!r}", service_key, "telemetry.enabled=false")
        service = ControlService(config)
        thread = threading.Thread(target=service.run, daemon=True)
        thread.start()
        try:
            assert wait_for(lambda: service.state.value == "ACTIVE", 20.0)
            assert service.link.counters.signing_rejected == 0
        finally:
            service.stop()
            thread.join(timeout=5)
    finally:
        gcs.close()
