"""MAVLink 2 signing on a pymavlink codec, as the MAVLink signing spec has it: the one setup
of the service's and the SITL's links (`setup_signing`).

It corrects two behaviours of pymavlink 2.4 (`MAVLink.check_signature` and the
`MAVLinkSigning.timestamp` that `sign_packet` uses):

- pymavlink's check_signature stores a frame's timestamp for its stream (link id, system,
  component) before it verifies the frame's signature. One forged frame with a valid CRC,
  any signature and a timestamp near 2**48 then makes every later genuine frame of that
  stream "old": a stranger without the key locks the autopilot out for good. Here a
  stream's timestamp is recorded only for a frame whose signature verifies, as ArduPilot
  does (signature first, then the timestamp). A new stream is still refused if its
  timestamp is more than 60 s behind ours.
- pymavlink sets a codec's signing timestamp once, at setup, and advances it by one unit
  (10 us) per signed frame: it falls behind the wall clock by about a second a second, and
  a peer started over 60 s later refuses it as a "bad new stream". Here every signed frame
  is stamped max(last + 1, now), now in 10 us units since 2015-01-01 (the spec's clock).

Not guaranteed: a stream's timestamps live in memory, so a receiver that (re)starts accepts
captured frames up to 60 s old once more (the spec's window; persisting the timestamps, as
the spec suggests, is not done).
"""

from __future__ import annotations

import hashlib
import hmac
import logging
import time
import types
from collections.abc import Callable

from pymavlink import mavutil

from smlc_rover.mavlink.untyped import Codec

log = logging.getLogger(__name__)
"""Each refusal logged in pymavlink's words ("old timestamp", "bad new stream", "sig mismatch"); a stream
is (link id, system, component)."""
EPOCH = 1420070400
"""2015-01-01 00:00 UTC, the signing timestamps' origin [s since the Unix epoch]."""
UNITS_PER_SECOND = 100_000
NEW_STREAM_WINDOW = 60 * UNITS_PER_SECOND
"""How far behind our timestamp a new stream's first timestamp may be (the spec's minute)."""

wall_clock: Callable[[], float] = time.time
"""The clock a signing state made without one reads [s since the Unix epoch] (tests replace it)."""


def stamp(seconds: float) -> int:
    """A wall-clock time [s since the Unix epoch] as a signing timestamp (0 before 2015)."""
    return max(0, int((seconds - EPOCH) * UNITS_PER_SECOND))


class ClockedSigning(mavutil.mavlink.MAVLinkSigning):  # type: ignore[misc]
    """pymavlink's signing state whose `timestamp` (the next frame's, read by sign_packet and
    wire) is never behind the wall clock: max(what was set, now)."""

    def __init__(self, clock: Callable[[], float] | None = None) -> None:
        self.clock = clock or wall_clock
        self._next = 0
        super().__init__()

    @property
    def timestamp(self) -> int:
        return max(self._next, stamp(self.clock()))

    @timestamp.setter
    def timestamp(self, value: int) -> None:
        self._next = value


def check_signature(mav: Codec, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
    """pymavlink's MAVLink.check_signature with the stream's timestamp recorded only once
    the signature verifies (see the module's docstring)."""
    signing = mav.signing
    link_id = msgbuf[-13]
    timestamp = int.from_bytes(msgbuf[-12:-6], "little")
    stream = (link_id, src_system, src_component)
    last = signing.stream_timestamps.get(stream)
    if last is not None:
        if timestamp <= last:  # a replay, or older than what this stream already sent
            log.info("MAVLink signing: old timestamp on stream %s", stream)
            return False
    elif timestamp + NEW_STREAM_WINDOW < signing.timestamp:
        behind = (signing.timestamp - timestamp) / UNITS_PER_SECOND
        log.info("MAVLink signing: bad new stream %s, %.1f s behind our clock", stream, behind)
        return False
    signature = hashlib.sha256(signing.secret_key + msgbuf[:-6]).digest()[:6]
    if not hmac.compare_digest(signature, bytes(msgbuf[-6:])):
        log.info("MAVLink signing: sig mismatch on stream %s", stream)
        return False
    if last is None:
        log.info("MAVLink signing: new stream %s", stream)
    signing.stream_timestamps[stream] = timestamp
    signing.timestamp = max(signing.timestamp, timestamp)
    return True


def setup_signing(
    mav: Codec,
    key: bytes,
    *,
    sign_outgoing: bool,
    link_id: int,
    allow_unsigned_callback: Callable[[Codec, int], bool] | None = None,
    clock: Callable[[], float] | None = None,
) -> None:
    """Sign `mav`'s frames (if sign_outgoing) with `key` and `link_id`, stamped on `clock`
    (default `wall_clock`); accept only input signed with `key`, or unsigned input that
    allow_unsigned_callback(mav, msgid) allows."""
    signing = ClockedSigning(clock)
    signing.secret_key = key
    signing.sign_outgoing = sign_outgoing
    signing.allow_unsigned_callback = allow_unsigned_callback
    signing.link_id = link_id
    mav.signing = signing
    mav.check_signature = types.MethodType(check_signature, mav)
