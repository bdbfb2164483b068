"""A UDP MAVLink transport that talks to one peer: exclusive bind, pinned destination.

pymavlink's `mavudp` binds with SO_REUSEADDR (so a second process can bind the same port
and share the traffic) and, listening, keeps every sender as a destination (a flood from
10 000 source ports fans every outgoing frame out to 10 000 addresses). Here the socket
is bound exclusively and frames go to `destination` only; datagrams from addresses that
are not `admitted` are dropped unread while `open` is false, and counted.
"""

from __future__ import annotations

import errno
import socket

from pymavlink import mavutil

Address = tuple[str, int]
READS_PER_RECV = 256
"""Datagrams from strangers skipped in one `recv` before it returns (a flood cannot hold it)."""


class PinnedUdp(mavutil.mavudp):
    """One UDP socket: listening (udpin) or sending to a fixed address (udpout)."""

    def __init__(self, host: str, port: int, listen: bool, source_system: int, source_component: int) -> None:
        """Bind host:port exclusively (listen), or send to host:port from the port the OS picks."""
        self.port = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            fixed = None if listen else (socket.gethostbyname(host), port)
            if fixed is None:
                self.port.bind((host, port))
            else:  # a loopback peer is answered from loopback only
                self.port.bind(("127.0.0.1" if fixed[0].startswith("127.") else "0.0.0.0", 0))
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
        """The next datagram from an admitted sender (or any while open); b"" when none is ready."""
        for _ in range(READS_PER_RECV):
            try:
                data, sender = self.port.recvfrom(65535)
            except OSError as exc:
                if exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK, errno.ECONNREFUSED):
                    return b""
                raise
            if self.open or sender in self.admitted:
                self.last_sender = sender
                return data
            self.strangers_dropped += 1
        return b""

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
