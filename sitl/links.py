"""MAVLink links: a pymavlink connection that parses input and sends as each emulated system.

Each emulated system (vehicle, lead) has its own encoder, so sequence numbers and
signing streams are per system as on a real network. Output frames are queued with
a release time (added latency) and written in batches: several frames per UDP
datagram, as ArduPilot does. On UDP a datagram carries whole frames, so a partial
frame left at its end is reported as truncated and discarded.
"""

from __future__ import annotations

import time

from pymavlink import mavutil

from sitl.counters import TRUNCATED
from smlc_rover.mavlink import wire
from smlc_rover.mavlink.config import parse_endpoint
from smlc_rover.mavlink.connection import LinkError, SigningKeyError, read_signing_key, require_mavlink2
from smlc_rover.mavlink.pinning import PeerPins
from smlc_rover.mavlink.udp import PinnedUdp
from smlc_rover.mavlink.untyped import Message
from smlc_rover.settings import ConfigError

mavlink = mavutil.mavlink
MAX_DATAGRAM = 1400
SIGNING_EPOCH = 1420070400
"""MAVLink signing timestamps count 10 us units since 2015-01-01."""


def load_signing_key(path: str) -> bytes:
    """The SITL's signing key: the service's key-file format (32 raw bytes or 64 hex digits)."""
    try:
        return read_signing_key(path)
    except SigningKeyError as exc:
        raise ConfigError(f"link.signing_key: {exc}") from None


def open_connection(url: str, sysid: int, compid: int) -> mavutil.mavfile:
    """UDP links on an exclusively bound, single-peer socket; anything else as pymavlink opens
    it. ValueError unless it speaks MAVLink 2 (pymavlink imported before `sitl` speaks 1)."""
    kind = url.partition(":")[0]
    if kind in ("udpin", "udpout", "udp"):
        endpoint = parse_endpoint(url)
        conn = PinnedUdp(endpoint.address, endpoint.number, endpoint.kind == "udpin", sysid, compid)
    else:
        conn = mavutil.mavlink_connection(url, source_system=sysid, source_component=compid)
    try:
        require_mavlink2(conn)
    except LinkError as exc:
        conn.close()
        raise ValueError(str(exc)) from None
    return conn


class Link:
    """One connection string's link: input parsing, per-system encoders, a timed output queue."""

    def __init__(
        self,
        url: str,
        systems: list[tuple[int, int]],
        key: bytes | None,
        link_id: int,
        peer_release_timeout: float = 10.0,
    ) -> None:
        """peer_release_timeout: a UDP link's proven peer silent this long [s] is released."""
        self.url = url
        sysid, compid = systems[0]
        self.conn = open_connection(url, sysid, compid)
        self.pins = (
            PeerPins(self.conn, "gcs", {"gcs": None}, peer_release_timeout)
            if isinstance(self.conn, PinnedUdp)
            else None
        )
        self.strangers = 0
        """Messages from a sender that is not this link's peer: dropped, never answered."""
        self.conn.mav.robust_parsing = True
        self.datagram = isinstance(self.conn, mavutil.mavudp)
        self.encoders = {s: mavlink.MAVLink(self.conn, s, c) for s, c in systems}
        self.heard = False
        self.delivered_ms: int | None = None
        """The newest lockstep marker (an ego position's time_boot_ms) written this period."""
        self._pending: list[tuple[float, bytes, int | None]] = []
        self._written: list[bytes] = []
        if key is not None:
            self._setup_signing(key, link_id)

    def _setup_signing(self, key: bytes, link_id: int) -> None:
        """Require signed input with `key` and sign every output frame."""
        stamp = int((max(time.time(), SIGNING_EPOCH) - SIGNING_EPOCH) * 100_000)
        for mav, outgoing in [(self.conn.mav, False)] + [(e, True) for e in self.encoders.values()]:
            mav.signing.secret_key = key
            mav.signing.sign_outgoing = outgoing
            mav.signing.allow_unsigned_callback = None
            mav.signing.link_id = link_id
            mav.signing.timestamp = stamp

    @property
    def local_port(self) -> int:
        """The local port of a socket link (the one the OS chose for port 0)."""
        sock = getattr(self.conn, "listen", None) or self.conn.port
        return sock.getsockname()[1]

    @property
    def bound_url(self) -> str:
        """The connection string with the port the OS chose for a listening link's port 0."""
        scheme, _, rest = self.url.partition(":")
        if scheme not in ("udpin", "tcpin"):
            return self.url
        host = rest.rpartition(":")[0]
        return f"{scheme}:{host}:{self.local_port}"

    def fileno(self) -> int | None:
        """The descriptor to wait on for input."""
        return self.conn.fd

    def read(self) -> list[Message]:
        """The frames that have arrived, parsed; rejects come back as BAD_DATA / UNKNOWN_n.

        A datagram link reads one datagram: the caller's select says when another waits (in
        lockstep one arrives per period, and reading on until none is left cost a failed
        recvfrom every period). A stream link reads all it has.

        A silent pinned peer is released first: strangers' datagrams are dropped unread,
        so a restarted ground station on a new port would otherwise never be admitted.
        """
        if self.pins is not None:
            self.pins.expire(time.monotonic())
        out: list[Message] = []
        for _ in range(1 if self.datagram else 256):
            accepting = getattr(self.conn, "listen", None) is not None and self.conn.port is None
            try:
                data = self.conn.recv(65536)
            except OSError:
                break
            if not data:
                if not out and not accepting:
                    self._drop_closed_tcp_peer()
                break
            messages = wire.parse_datagram(self.conn.mav, data)
            if self.datagram and self.conn.mav.buf_len() > 0:
                messages.append(self._discard_partial())
            sender = getattr(self.conn, "last_sender", None)
            for msg in messages:
                msg.sender = sender
            out.extend(messages)
        if not self.heard:
            self.heard = any(m.get_type() != "BAD_DATA" for m in out)
        return out

    def admit(self, msg: Message, proves: bool) -> bool:
        """Whether `msg` comes from this link's peer; `proves` pins an unpinned peer to its
        sender (the caller's proof: a valid message from the GCS id). Never False on TCP or
        serial links, which have one peer by construction."""
        pins, sender = self.pins, getattr(msg, "sender", None)
        if pins is None or sender is None:
            return True
        now = time.monotonic()
        pins.expire(now)
        if pins.name_of(sender) == "gcs":
            pins.heard("gcs", now)
            return True
        if pins.unpinned("gcs") and proves:
            pins.pin("gcs", sender, now)
            return True
        self.strangers += 1
        return False

    @property
    def strangers_total(self) -> int:
        """Strangers' messages seen and their datagrams dropped unread."""
        return self.strangers + getattr(self.conn, "strangers_dropped", 0)

    def _discard_partial(self) -> Message:
        """Drop a frame cut short at the end of a datagram, reported as BAD_DATA."""
        mav = self.conn.mav
        rest = bytes(mav.buf[mav.buf_index :])
        mav.buf, mav.buf_index = bytearray(), 0
        mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        return mavlink.MAVLink_bad_data(rest, TRUNCATED)

    def _drop_closed_tcp_peer(self) -> None:
        """A readable TCP socket that returns no data was closed by the peer: listen again."""
        listen = getattr(self.conn, "listen", None)
        if listen is not None and self.conn.port is not None:
            self.conn.port.close()
            self.conn.port = None
            self.conn.fd = listen.fileno()

    def queue(self, sysid: int, msg: Message, release: float, marker: int | None = None) -> None:
        """Encode `msg` as system `sysid` now; write it at simulation time `release`.

        `marker` tags the frame that a lockstep controller must acknowledge once written.
        """
        self._pending.append((release, wire.frame(self.encoders[sysid], msg), marker))

    def new_period(self) -> None:
        """Forget what the last period wrote (its marker and frames)."""
        self.delivered_ms = None
        self._written.clear()

    def resend(self) -> None:
        """Write this period's frames again (for a lockstep controller that missed them)."""
        for data in self._written:
            self._send(data)

    def flush(self, now: float) -> None:
        """Write every queued frame released by `now`, several frames per write."""
        if not self._pending:
            return
        limit = now + 1e-9
        pending = self._pending
        due = [p for p in pending if p[0] <= limit]
        self._pending = [] if len(due) == len(pending) else [p for p in pending if p[0] > limit]
        chunk: list[bytes] = []
        size = 0
        for _, frame, marker in due:
            if marker is not None:
                self.delivered_ms = max(marker, self.delivered_ms or 0)
            if size + len(frame) > MAX_DATAGRAM:
                self._write(b"".join(chunk))
                chunk, size = [], 0
            chunk.append(frame)
            size += len(frame)
        if chunk:
            self._write(b"".join(chunk))

    def _write(self, data: bytes) -> None:
        self._written.append(data)
        self._send(data)

    def _send(self, data: bytes) -> None:
        try:
            self.conn.write(data)
        except OSError:
            pass

    def close(self) -> None:
        """Close the connection."""
        self.conn.close()
