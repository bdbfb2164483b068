"""A UDP MAVLink transport that talks to one peer: exclusive bind, pinned destination.

pymavlink's `mavudp` binds with SO_REUSEADDR (so a second process can bind the same port
and share the traffic) and, listening, keeps every sender as a destination (a flood from
10 000 source ports fans every outgoing frame out to 10 000 addresses). Here the socket
is bound exclusively and frames go to `destination` only; datagrams from addresses that
are not `admitted` are dropped unread while `open` is false, and counted. While `open`, a
stranger's datagrams are read within a budget only (STRANGER_BYTES_PER_S, at most
STRANGER_BURST_BYTES at once): the rest are dropped unread and counted, so that a flood from
strangers while a peer still has to prove itself cannot starve the admitted peers, whose
datagrams are always read.

On Linux a socket opened with `report_refused` also hears when the destination's port is
closed (an ICMP port unreachable for a datagram sent there): `recv` raises
ConnectionRefusedError. Without it (the service's links) the kernel ignores such ICMP
errors on an unconnected socket, as before.
"""

from __future__ import annotations

import errno
import socket
import sys
import time

from pymavlink import mavutil

Address = tuple[str, int]
READS_PER_RECV = 256
"""Datagrams from strangers skipped in one `recv` before it returns (a flood cannot hold it)."""
STRANGER_BYTES_PER_S = 65536
"""What strangers' datagrams may bring to be read (and so parsed) per second while `open`. The
parse costs about 170 ns a byte (1386-byte datagrams of heartbeats, the wire path, measured on
a loaded 2-CPU machine): at most ~11 ms a second, about 1 % of a CPU, however hard strangers
flood. A peer that still has to prove itself needs one heartbeat; an autopilot streaming at
the service's requested rates (100 Hz positions and IMUs, 50 Hz attitude) sends about
20 kB/s, well within it, so without a flood nothing it sends is dropped."""
STRANGER_BURST_BYTES = 8192
"""The most of STRANGER_BYTES_PER_S saved up, so the most read from strangers in one poll:
about 1.4 ms of parsing, within a 10 ms period. Above five of ArduPilot's (and the SITL's)
datagrams, which carry at most ~1400 bytes; a stranger's datagram larger than this is
never read."""
STRANGER_DATAGRAM_COST = 64
"""Bytes charged to the budget for each stranger's datagram read, on top of its length: a
datagram costs ~7 us to parse however short (a flood of 1-byte datagrams is bounded too)."""
IP_RECVERR = 11
"""Linux's socket option (<linux/in.h>; Python's socket module lacks it) that queues ICMP
errors on an unconnected UDP socket instead of dropping them."""
ERROR_CMSG_SPACE = socket.CMSG_SPACE(32)
"""Room for one queued error's control message: sock_extended_err and the ICMP sender."""


class PinnedUdp(mavutil.mavudp):
    """One UDP socket: listening (udpin) or sending to a fixed address (udpout)."""

    def __init__(
        self,
        host: str,
        port: int,
        listen: bool,
        source_system: int,
        source_component: int,
        report_refused: bool = False,
    ) -> None:
        """Bind host:port exclusively (listen), or send to host:port from the port the OS picks.

        report_refused: `recv` raises ConnectionRefusedError once the destination's port is
        reported closed (Linux only; elsewhere nothing is reported)."""
        self.port = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.report_refused = report_refused and sys.platform == "linux"
        try:
            fixed = None if listen else (socket.gethostbyname(host), port)
            if fixed is None:
                self.port.bind((host, port))
            else:  # a loopback peer is answered from loopback only
                self.port.bind(("127.0.0.1" if fixed[0].startswith("127.") else "0.0.0.0", 0))
            if self.report_refused:
                self.port.setsockopt(socket.IPPROTO_IP, IP_RECVERR, 1)
        except OSError:
            self.port.close()
            raise
        mavutil.set_close_on_exec(self.port.fileno())
        self.port.setblocking(False)
        self.udp_server = listen
        self.broadcast = False
        self.last_address: Address | None = None
        self.timeout = 0
        self.clients: set[Address] = set()
        self.clients_last_alive: dict[Address, float] = {}
        self.resolved_destination_addr = None
        self.destination_addr = fixed
        self.destination: Address | None = fixed
        """Where every frame goes (None: nowhere yet)."""
        self.admitted: set[Address] = set() if fixed is None else {fixed}
        """Senders whose datagrams are read."""
        self.open = fixed is None
        """Whether datagrams from strangers are read too (a peer still has to prove itself)."""
        self.last_sender: Address | None = None
        self.strangers_dropped = 0
        self._stranger_budget = float(STRANGER_BURST_BYTES)
        self._budget_at = time.monotonic()
        self.unsent = 0
        self._held: list[bytes] | None = None
        """Frames written while output is held (`hold`), sent by `release` as one datagram."""
        device = f"{'udpin' if listen else 'udpout'}:{host}:{port}"
        mavutil.mavfile.__init__(
            self,
            self.port.fileno(),
            device,
            source_system=source_system,
            source_component=source_component,
            input=listen,
        )

    @property
    def local_address(self) -> Address:
        """The bound address (the port the OS chose for port 0)."""
        return self.port.getsockname()

    def recv(self, n: int | None = None) -> bytes:
        """The next datagram from an admitted sender (or, while open, a stranger's within the
        budget: STRANGER_BYTES_PER_S); b"" when none is ready.

        With report_refused, ConnectionRefusedError when the destination's port was reported
        closed since the last call."""
        for _ in range(READS_PER_RECV):
            try:
                data, sender = self.port.recvfrom(65535)
            except OSError as exc:
                if exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK, errno.ECONNREFUSED):
                    if self.report_refused and self._destination_refused():
                        raise ConnectionRefusedError(
                            errno.ECONNREFUSED, f"port closed at {self.destination}"
                        ) from None
                    return b""
                raise
            if sender in self.admitted or (self.open and self._within_budget(len(data))):
                self.last_sender = sender
                return data
            self.strangers_dropped += 1
        return b""

    def _within_budget(self, size: int) -> bool:
        """Whether a stranger's datagram of `size` bytes may be read now (then charged to the
        budget, refilled at STRANGER_BYTES_PER_S up to STRANGER_BURST_BYTES)."""
        now = time.monotonic()
        saved = self._stranger_budget + (now - self._budget_at) * STRANGER_BYTES_PER_S
        budget = min(float(STRANGER_BURST_BYTES), saved)
        self._budget_at = now
        cost = size + STRANGER_DATAGRAM_COST
        if cost > budget:
            self._stranger_budget = budget
            return False
        self._stranger_budget = budget - cost
        return True

    def _destination_refused(self) -> bool:
        """Empty the error queue (while it holds anything the socket stays readable); whether
        it held a port unreachable for a datagram to the destination.

        Each error names the address its datagram went to. This socket sends to its
        destination only, so an error about another address is about an earlier destination
        (a peer released since): no refusal of the current one."""
        refused = False
        while True:
            try:
                _, ancillary, _, address = self.port.recvmsg(0, ERROR_CMSG_SPACE, socket.MSG_ERRQUEUE)
            except BlockingIOError:
                return refused
            if address == self.destination and _queued_errno(ancillary) == errno.ECONNREFUSED:
                refused = True

    def write(self, buf: bytes) -> None:
        """Send `buf` to the destination only; counted as unsent while there is none."""
        if self.destination is None:
            self.unsent += 1
            return
        if self._held is not None:
            self._held.append(buf)
            return
        self.port.sendto(buf, self.destination)

    def hold(self) -> None:
        """Keep what is written from now on until `release` (frames still count as sent)."""
        if self._held is None:
            self._held = []

    def release(self) -> None:
        """Send what was held as one datagram (OSError as `write` raises it); stop holding."""
        held, self._held = self._held, None
        if held and self.destination is not None:
            self.port.sendto(b"".join(held), self.destination)


def _queued_errno(ancillary: list[tuple[int, int, bytes]]) -> int | None:
    """The errno of a queued error: the first field of its sock_extended_err (None if absent)."""
    for level, kind, data in ancillary:
        if level == socket.IPPROTO_IP and kind == IP_RECVERR and len(data) >= 4:
            return int.from_bytes(data[:4], sys.byteorder)
    return None
