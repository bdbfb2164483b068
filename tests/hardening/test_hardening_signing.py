"""Issue 12, MAVLink 2 signing end to end: the service and the SITL with one key-file format
(the service's file in hex, the SITL's raw); a key mismatch keeps the service WAITING."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
from service_helpers import service_config, wait_for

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
