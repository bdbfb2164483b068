"""MAVLink links: a pymavlink connection that parses input and sends as each emulated system.

Each emulated system (vehicle, lead) has its own encoder, so sequence numbers and
signing streams are per system as on a real network. Output frames are queued with
a release time (added latency) and written in batches: several frames per UDP
datagram, as ArduPilot does. On UDP a datagram carries whole frames, so a partial
frame left at its end is reported as truncated and discarded.

A UDP link's ground station is pinned on its proof; nothing is written to it while the
kernel reports its port closed (a listening link's socket asks for that), until it speaks
again, and it is released after `peer_release_timeout` of silence. While nothing is
written, nothing is encoded for the link.
"""

from __future__ import annotations

import logging
import time

from pymavlink import mavutil

from sitl.counters import TRUNCATED
from smlc_rover.mavlink import wire
from smlc_rover.mavlink.config import parse_endpoint
from smlc_rover.mavlink.connection import LinkError, SigningKeyError, read_signing_key, require_mavlink2
from smlc_rover.mavlink.pinning import PeerPins
from smlc_rover.mavlink.signing import setup_signing
from smlc_rover.mavlink.udp import PinnedUdp
from smlc_rover.mavlink.untyped import Message
from smlc_rover.settings import ConfigError

log = logging.getLogger("sitl")

mavlink = mavutil.mavlink
MAX_DATAGRAM = 1400
QueuedFrame = tuple[float, int, Message, int | None]
"""A frame waiting to be written: release time [s], sending system, message, lockstep marker."""


def load_signing_key(path: str) -> bytes:
    """The SITL's signing key: the service's key-file format (32 raw bytes or 64 hex digits)."""
    try:
        return read_signing_key(path)
    except SigningKeyError as exc:
        raise ConfigError(f"link.signing_key: {exc}") from None


def open_connection(url: str, sysid: int, compid: int) -> mavutil.mavfile:
    """UDP links on an exclusively bound, single-peer socket (a listening one told when its
    peer's port is closed); anything else as pymavlink opens it. ValueError unless it speaks
    MAVLink 2 (pymavlink imported before `sitl` speaks 1)."""
    kind = url.partition(":")[0]
    if kind in ("udpin", "udpout", "udp"):
        endpoint = parse_endpoint(url)
        listen = endpoint.kind == "udpin"
        conn = PinnedUdp(endpoint.address, endpoint.number, listen, sysid, compid, report_refused=listen)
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
        self.unaddressed = 0
        """Frames released while the link had no destination (its ground station not proven
        yet, or gone): never encoded."""
        self.conn.mav.robust_parsing = True
        self.datagram = isinstance(self.conn, mavutil.mavudp)
        self.encoders = {s: mavlink.MAVLink(self.conn, s, c) for s, c in systems}
        self.heard = False
        self.delivered_ms: int | None = None
        """The newest lockstep marker (an ego position's time_boot_ms) written this period."""
        self._pending: list[QueuedFrame] = []
        self._written: list[bytes] = []
        self._unaddressed_frames: list[QueuedFrame] = []
        """This period's frames released while the link had no destination (unencoded)."""
        if key is not None:
            self._setup_signing(key, link_id)

    def _setup_signing(self, key: bytes, link_id: int) -> None:
        """Require signed input with `key` and sign every output frame."""
        for mav, outgoing in [(self.conn.mav, False)] + [(e, True) for e in self.encoders.values()]:
            setup_signing(mav, key, sign_outgoing=outgoing, link_id=link_id)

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
            except ConnectionRefusedError:
                self._mute_refused_peer()
                break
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
            if self.conn.destination is None:  # muted on a refusal: it speaks, so it listens
                self.conn.destination = sender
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

    def _mute_refused_peer(self) -> None:
        """Stop writing to the ground station whose port the kernel reported closed, but keep
        it pinned: a forged port unreachable (red team) must not hand the link to a stranger.
        Its next message resumes the streams (`admit`); silence releases it after
        peer_release_timeout, as any peer."""
        address = self.conn.destination
        if address is None or self.pins is None or self.pins.name_of(address) != "gcs":
            return
        self.conn.destination = None
        log.info(
            "%s: the ground station at %s:%d closed its port: not streamed to until it speaks again",
            self.url,
            *address,
        )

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
        """Queue `msg` from system `sysid` for simulation time `release`; it is encoded when
        written (`flush`), so nothing is encoded for a UDP link without a destination.

        `marker` tags the frame that a lockstep controller must acknowledge once written.
        """
        self._pending.append((release, sysid, msg, marker))

    def new_period(self) -> None:
        """Forget what the last period wrote (its marker and frames); release a peer silent for
        peer_release_timeout (`read` and `admit` do too, but only once the socket is readable:
        a silent peer's may never be)."""
        self.delivered_ms = None
        self._written.clear()
        self._unaddressed_frames.clear()
        if self.pins is not None:
            self.pins.expire(time.monotonic())

    def resend(self) -> None:
        """Write this period's frames again (for a lockstep controller that missed them), and
        those released while the link had no destination if it has one now (a controller
        that proved itself after the batch went out)."""
        for data in self._written:
            self._send(data)
        if self._unaddressed_frames and self._addressed():
            frames, self._unaddressed_frames = self._unaddressed_frames, []
            self._write_frames(frames)

    def flush(self, now: float) -> None:
        """Write every queued frame released by `now`, several frames per write. Without a
        destination none is encoded: they count in `unaddressed` (and their markers as
        delivered, as written to nowhere), kept for `resend`."""
        if not self._pending:
            return
        limit = now + 1e-9
        pending = self._pending
        due = [p for p in pending if p[0] <= limit]
        self._pending = [] if len(due) == len(pending) else [p for p in pending if p[0] > limit]
        if self._addressed():
            self._write_frames(due)
            return
        self.unaddressed += len(due)
        self._unaddressed_frames += due
        self._deliver_markers(due)

    def _deliver_markers(self, frames: list[QueuedFrame]) -> None:
        """Note the newest lockstep marker among `frames` as delivered this period."""
        markers = [marker for *_, marker in frames if marker is not None]
        if markers:
            self.delivered_ms = max(*markers, self.delivered_ms or 0)

    def _addressed(self) -> bool:
        """Whether written frames go anywhere: a UDP link only once it has a destination."""
        return self.pins is None or self.conn.destination is not None

    def _write_frames(self, frames: list[QueuedFrame]) -> None:
        """Encode `frames` and write them in as few datagrams as MAX_DATAGRAM allows; the
        newest marker among them is delivered."""
        self._deliver_markers(frames)
        chunk: list[bytes] = []
        size = 0
        for _, sysid, msg, _marker in frames:
            frame = wire.frame(self.encoders[sysid], msg)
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
