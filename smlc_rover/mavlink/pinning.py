"""Which addresses a PinnedUdp link talks to: named peers, fixed or pinned on proof, released on silence.

Each peer (the service's "vehicle" and "lead", the SITL's "gcs") is either fixed by
configuration or pinned to the first sender that proves itself (the caller decides
what proof is); while any peer is unpinned, strangers' datagrams are still read (one
of them may be the peer) within a budget (udp.STRANGER_BYTES_PER_S: a flood cannot starve
the peers already pinned), afterwards they are dropped unread. Only the peers the caller
needs are named: one never needed would never prove itself and hold the link open for good
(the service's lead when it comes from the range sensor). A pinned peer silent for
`peer_release_timeout` seconds is released, so a restarted peer on a new port is found again
(0: never released). Frames go to the `destination` peer only.
"""

from __future__ import annotations

import math
import socket
from collections.abc import Mapping

from smlc_rover.mavlink.udp import Address, PinnedUdp


class PeerPins:
    """The named peers of one PinnedUdp, kept in step with its destination and admitted set."""

    def __init__(
        self,
        conn: PinnedUdp,
        destination: str,
        fixed: Mapping[str, Address | None],
        peer_release_timeout: float,
    ) -> None:
        """fixed: every peer's name and configured address (None: pinned on proof)."""
        self.conn = conn
        self.destination = destination
        self.fixed = {name: addr for name, addr in fixed.items() if addr is not None}
        self.peer_release_timeout = peer_release_timeout
        self.addresses: dict[str, Address | None] = dict(fixed)
        self.heard_at: dict[str, float] = {name: -math.inf for name in fixed}
        self.pinned = 0
        self.released = 0
        self._names: dict[Address, str] = {}
        """Peer name by address, kept by `_apply` (looked up for every message received)."""
        self._oldest_heard = math.inf
        """When the longest-silent releasable peer was last heard (inf: none can be released).
        `expire` is asked for every datagram and every message: while even that peer is not
        silent it answers at once. A peer heard since only makes it older, never newer."""
        if conn.destination is not None:  # udpout: the configured destination is the peer
            self.fixed.setdefault(destination, conn.destination)
            self.addresses[destination] = self.fixed[destination]
        self._apply()

    def name_of(self, sender: Address) -> str | None:
        """The peer `sender` is, if any (the first named, when peers share an address)."""
        return self._names.get(sender)

    def pin(self, name: str, sender: Address, now: float) -> None:
        """Pin peer `name` to `sender` (if it is still unpinned)."""
        if self.addresses[name] is None:
            self.addresses[name] = sender
            self.pinned += 1
            self.heard(name, now)
            self._apply()

    def heard(self, name: str, now: float) -> None:
        """Peer `name` sent something valid at `now` (the clock never goes back: `expire`'s
        early answer relies on it)."""
        self.heard_at[name] = now

    def unpinned(self, name: str) -> bool:
        """Whether peer `name` is still waiting for its proof."""
        return self.addresses[name] is None

    def expire(self, now: float) -> list[str]:
        """Release the peers silent for peer_release_timeout seconds (never the fixed ones, nor one
        that shares its address with a peer still heard: a lead routed by a live autopilot
        stays its own, however long the lead itself is silent)."""
        if now - self._oldest_heard <= self.peer_release_timeout:
            return []  # the same test as `silent`, on the peer closest to it

        def silent(name: str) -> bool:
            return now - self.heard_at[name] > self.peer_release_timeout

        gone = [
            n
            for n, a in self.addresses.items()
            if a is not None
            and n not in self.fixed
            and silent(n)
            and not any(m != n and b == a and not silent(m) for m, b in self.addresses.items())
        ]
        for name in gone:
            self.release(name)
        if not gone:
            self._oldest_heard = self._releasable_heard()
        return gone

    def release(self, name: str) -> bool:
        """Unpin peer `name` so that it must prove itself again (never a fixed one); True if it
        was pinned."""
        if name in self.fixed or self.addresses[name] is None:
            return False
        self.addresses[name] = None
        self.released += 1
        self._apply()
        return True

    def _releasable_heard(self) -> float:
        """When the longest-silent peer pinned on proof was last heard; inf if none is, or if
        peers are never released."""
        if self.peer_release_timeout <= 0:
            return math.inf
        heard = [self.heard_at[n] for n, a in self.addresses.items() if a is not None and n not in self.fixed]
        return min(heard, default=math.inf)

    def _apply(self) -> None:
        """Point the transport at the destination peer; read strangers while one is unpinned."""
        conn = self.conn
        pinned = [(n, a) for n, a in self.addresses.items() if a is not None]
        self._names = {a: n for n, a in reversed(pinned)}  # the first name of an address wins
        conn.destination = self.addresses[self.destination]
        conn.admitted = {a for a in self.addresses.values() if a is not None}
        conn.open = any(a is None for a in self.addresses.values())
        self._oldest_heard = self._releasable_heard()


class RecentAddresses:
    """The last `size` distinct addresses noted: a flood from many source ports makes it
    forget the longest unnoted, never grow past its size."""

    def __init__(self, size: int) -> None:
        self.size = size
        self._noted: dict[Address, None] = {}
        """In the order last noted, oldest first."""

    def note(self, address: Address) -> None:
        """Remember `address` as the newest."""
        noted = self._noted
        noted.pop(address, None)
        noted[address] = None
        if len(noted) > self.size:
            del noted[next(iter(noted))]

    def __contains__(self, address: object) -> bool:
        """Whether `address` is among the last `size` noted."""
        return address in self._noted


def parse_address(text: str) -> Address:
    """HOST:PORT as an address, or ValueError saying what is wrong."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) <= 65535:
        raise ValueError(f"{text!r} is not HOST:PORT with a port in 1..65535")
    return host, int(port)


def resolve_address(text: str | None) -> Address | None:
    """HOST:PORT with the host as the IP address recvfrom reports (None stays None)."""
    if text is None:
        return None
    host, port = parse_address(text)
    try:
        return socket.gethostbyname(host), port
    except OSError as exc:
        raise ValueError(f"{text!r}: cannot resolve {host!r} ({exc})") from None
