"""MAVLink 2 signing: outgoing messages signed; unsigned or wrongly signed ones rejected."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from mavlink_helpers import VEHICLE, Peer, mavlink, poll_until

from smlc_rover.mavlink import VehicleLink, VehicleStatus

KEY = bytes(range(100, 132))


def heartbeat(peer: Peer) -> None:
    peer.send(
        peer.mav.heartbeat_encode(
            mavlink.MAV_TYPE_GROUND_ROVER,
            mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
            mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            4,
            mavlink.MAV_STATE_STANDBY,
        )
    )


def statuses(link: VehicleLink, timeout: float = 0.5) -> list[VehicleStatus]:
    events = poll_until(link, lambda e: any(isinstance(x, VehicleStatus) for x in e), timeout)
    return [e for e in events if isinstance(e, VehicleStatus)]


def test_signed_link_signs_and_rejects_unsigned(
    tmp_path: Path, make_link: Callable[..., tuple[VehicleLink, int]], make_peer: Callable[..., Peer]
) -> None:
    key_file = tmp_path / "link.key"
    key_file.write_bytes(KEY)
    link, port = make_link(signing_key_file=str(key_file))
    signed = make_peer(port, VEHICLE)
    signed.conn.setup_signing(KEY, sign_outgoing=True)
    heartbeat(signed)
    assert [s.mode_name for s in statuses(link)] == ["HOLD"]

    link.send_heartbeat()
    link.send_throttle(0.2)
    (beat,) = signed.collect("HEARTBEAT")
    (control,) = signed.collect("MANUAL_CONTROL")
    assert beat.get_signed() and control.get_signed() and control.z == 200

    unsigned = make_peer(port, VEHICLE)
    heartbeat(unsigned)
    wrong_key = make_peer(port, VEHICLE)
    wrong_key.conn.setup_signing(bytes(32), sign_outgoing=True)
    heartbeat(wrong_key)
    assert statuses(link) == []
    assert link.counters.signing_rejected == 2
    assert link.counters.received == {"HEARTBEAT": 1}


def test_unsigned_link_accepts_signed_and_unsigned(
    make_link: Callable[..., tuple[VehicleLink, int]], make_peer: Callable[..., Peer]
) -> None:
    link, port = make_link()
    signed = make_peer(port, VEHICLE)
    signed.conn.setup_signing(KEY, sign_outgoing=True)
    heartbeat(signed)
    signed.conn.mav.signing.sign_outgoing = False
    heartbeat(signed)
    events = poll_until(link, lambda e: len(e) >= 2)
    assert len([e for e in events if isinstance(e, VehicleStatus)]) == 2
    assert link.counters.signing_rejected == 0
