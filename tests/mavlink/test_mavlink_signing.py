"""MAVLink 2 signing: outgoing messages signed; unsigned or wrongly signed ones rejected; a
forged frame sets no stream's timestamp; outgoing timestamps follow the wall clock."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from mavlink_helpers import VEHICLE, Peer, mavlink, poll_until
from signing_helpers import FORGED_LINK_IDS, GENUINE_LINK_ID, WallClock, forged_datagram, signature_timestamp

from smlc_rover.mavlink import VehicleLink, VehicleStatus, wire
from smlc_rover.mavlink.signing import setup_signing, stamp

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


def signed_link_and_vehicle(
    tmp_path: Path,
    make_link: Callable[..., tuple[VehicleLink, int]],
    make_peer: Callable[..., Peer],
    link_id: int = GENUINE_LINK_ID,
) -> tuple[VehicleLink, int, Peer]:
    """A link with KEY in a key file, its port, and the vehicle signing with KEY and `link_id`."""
    key_file = tmp_path / "link.key"
    key_file.write_bytes(KEY)
    link, port = make_link(signing_key_file=str(key_file))
    vehicle = make_peer(port, VEHICLE)
    vehicle.conn.setup_signing(KEY, sign_outgoing=True, link_id=link_id)
    return link, port, vehicle


def test_signed_link_signs_and_rejects_unsigned(
    tmp_path: Path, make_link: Callable[..., tuple[VehicleLink, int]], make_peer: Callable[..., Peer]
) -> None:
    link, port, signed = signed_link_and_vehicle(tmp_path, make_link, make_peer)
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


@pytest.mark.parametrize("sender", ["the vehicle's own address, after its first frame", "a stranger, before"])
def test_a_forged_frame_with_a_huge_timestamp_locks_no_stream_out(
    tmp_path: Path,
    make_link: Callable[..., tuple[VehicleLink, int]],
    make_peer: Callable[..., Peer],
    sender: str,
) -> None:
    link, port, vehicle = signed_link_and_vehicle(tmp_path, make_link, make_peer)  # a link id forged
    if sender.startswith("a stranger"):
        make_peer(port, VEHICLE).raw(forged_datagram(VEHICLE))
    else:
        heartbeat(vehicle)
        assert len(statuses(link)) == 1
        vehicle.raw(forged_datagram(VEHICLE))
    poll_until(link, lambda _: link.counters.signing_rejected >= FORGED_LINK_IDS)
    assert link.counters.signing_rejected == FORGED_LINK_IDS
    for _ in range(3):
        heartbeat(vehicle)
        assert len(statuses(link)) == 1  # the genuine frames after the forged ones still count
    assert link.counters.signing_rejected == FORGED_LINK_IDS


def codec(clock: Callable[[], float], system: int = VEHICLE, key: bytes = KEY, link_id: int = 7) -> Any:
    """A pymavlink codec writing nowhere, signing with `key` and `link_id` on `clock`."""
    mav = mavlink.MAVLink(None, system, 1)
    setup_signing(mav, key, sign_outgoing=True, link_id=link_id, clock=clock)
    return mav


def accepts(receiver: Any, frame: bytes) -> bool:
    """Whether `receiver` takes the signed frame."""
    try:
        receiver.decode(bytearray(frame))
    except mavlink.MAVError:
        return False
    return True


def test_a_verified_frame_only_sets_its_stream_timestamp_and_a_new_stream_may_be_a_minute_behind() -> None:
    now = 1.8e9
    receiver = codec(lambda: now, system=250)
    forger = codec(lambda: now + 1000, key=bytes(32))
    genuine = codec(lambda: now)
    beat = genuine.heartbeat_encode(mavlink.MAV_TYPE_GROUND_ROVER, 3, 0, 0, 4)
    assert not accepts(receiver, beat.pack(forger))
    assert receiver.signing.stream_timestamps == {}
    first = beat.pack(genuine)
    assert accepts(receiver, first)
    assert not accepts(receiver, first)  # a replay: its stream's timestamp is not newer
    assert not accepts(receiver, beat.pack(forger))
    assert accepts(receiver, beat.pack(genuine))
    late = receiver.signing.timestamp
    # a new stream (link id) more than a minute behind the receiver is refused, one within it taken
    assert not accepts(receiver, beat.pack(codec(lambda: now - 60.01, link_id=8)))
    assert accepts(receiver, beat.pack(codec(lambda: now - 59.99, link_id=9)))
    assert receiver.signing.timestamp == late


@pytest.mark.parametrize("encoder", ["wire", "pymavlink"])
def test_signed_frames_are_stamped_with_the_wall_clock_and_always_newer(encoder: str) -> None:
    clock = WallClock()
    clock.frozen = 1.8e9
    mav = codec(clock)
    beat = mav.heartbeat_encode(mavlink.MAV_TYPE_GROUND_ROVER, 3, 0, 0, 4)
    pack = (lambda: wire.frame(mav, beat)) if encoder == "wire" else (lambda: beat.pack(mav))
    start = stamp(clock())
    assert [signature_timestamp(pack()) for _ in range(3)] == [start, start + 1, start + 2]
    clock.offset = 3600.0  # an hour of sending later
    assert signature_timestamp(pack()) == start + 3600 * 100_000
    clock.offset = -3600.0  # the clock stepped back: still newer than the last frame
    assert signature_timestamp(pack()) == start + 3600 * 100_000 + 1


def test_the_link_signs_on_the_wall_clock(
    tmp_path: Path,
    wall_clock: WallClock,
    make_link: Callable[..., tuple[VehicleLink, int]],
    make_peer: Callable[..., Peer],
) -> None:
    link, port, vehicle = signed_link_and_vehicle(tmp_path, make_link, make_peer)
    heartbeat(vehicle)
    assert len(statuses(link)) == 1
    for offset in (0.0, 75.0, 3600.0):  # the link used for an hour
        wall_clock.offset = offset
        before = stamp(wall_clock())
        link.send_heartbeat()
        (beat,) = vehicle.collect("HEARTBEAT")
        assert before <= signature_timestamp(beat.get_msgbuf()) <= stamp(wall_clock())
