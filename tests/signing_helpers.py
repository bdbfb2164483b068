"""Helpers of the MAVLink 2 signing tests (service and SITL): a forged datagram, a movable
wall clock for every signing state, the timestamp of a signed frame."""

from __future__ import annotations

import time

import pytest

import smlc_rover  # noqa: F401  (first: sets MAVLINK20=1 before pymavlink.mavutil is imported)

# isort: split
from pymavlink import mavutil

from smlc_rover.mavlink import signing

mavlink = mavutil.mavlink
FORGED_TIMESTAMP = 2**48 - 2
FORGED_LINK_IDS = 64
"""The link ids a forged datagram poisons: every genuine sender of these tests signs with a
lower one (GENUINE_LINK_ID, the service's 0, the SITL's links' 1, 2, ...), and 64 frames
(2.2 KB) fit what a link still open to strangers reads of them at once
(smlc_rover.mavlink.udp.STRANGER_BURST_BYTES): the forgery reaches the signature check."""
GENUINE_LINK_ID = 7
"""The link id the tests' signed peers sign with."""


def forged_datagram(system: int, component: int = 1) -> bytes:
    """FORGED_LINK_IDS HEARTBEATs as `system`/`component` in one datagram, one per link id,
    each with a valid CRC, a signature by no one's key and the timestamp 2**48 - 2: what
    locked a pymavlink receiver out of those streams of that system and component for good."""
    frames = []
    for link_id in range(FORGED_LINK_IDS):
        mav = mavlink.MAVLink(None, system, component)
        mav.signing.secret_key = bytes(32)  # nobody's key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = link_id
        mav.signing.timestamp = FORGED_TIMESTAMP
        frames.append(mav.heartbeat_encode(mavlink.MAV_TYPE_GROUND_ROVER, 3, 0x81, 0, 4).pack(mav))
    return b"".join(frames)


def signature_timestamp(frame: bytes | bytearray) -> int:
    """The 48-bit timestamp of a signed frame's signature [10 us since 2015-01-01]."""
    return int.from_bytes(frame[-12:-6], "little")


class WallClock:
    """A wall clock a test moves: time.time() (or `frozen`) + offset [s]."""

    def __init__(self) -> None:
        self.offset = 0.0
        self.frozen: float | None = None

    def __call__(self) -> float:
        return (time.time() if self.frozen is None else self.frozen) + self.offset


@pytest.fixture
def wall_clock(monkeypatch: pytest.MonkeyPatch) -> WallClock:
    """The clock of every signing state made during the test (the service's and the SITL's)."""
    clock = WallClock()
    monkeypatch.setattr(signing, "wall_clock", clock)
    return clock
