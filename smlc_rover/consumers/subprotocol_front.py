"""A TCP front for the Foxglove WebSocket server that also admits clients of the classic subprotocol.

foxglove-sdk's server accepts only `foxglove.sdk.v1` (and `.v1.1`) in the handshake
and answers HTTP 400 to a client that offers just `foxglove.websocket.v1` (the
`@foxglove/ws-protocol` library's default, older Foxglove Studio releases and their
forks). The messages of the two are the same for what the bridge sends (server
info, advertise, subscribe, message data, status), so this front relays each
connection byte for byte to the SDK's server on loopback and touches only the
handshake: a client offering the classic subprotocol and not the SDK's is
presented to the server as `foxglove.sdk.v1`, and the server's answer is given
back to it as `foxglove.websocket.v1`. Clients offering the SDK's pass unchanged.
"""

from __future__ import annotations

import socket

from smlc_rover.consumers.tcp_relay import TcpRelay

CLASSIC = "foxglove.websocket.v1"
CURRENT = "foxglove.sdk.v1"
_HEADER = "sec-websocket-protocol"
_END = b"\r\n\r\n"
MAX_HANDSHAKE = 16 * 1024  # bytes of HTTP head accepted before the connection is dropped


class HandshakeError(ValueError):
    """A connection's HTTP head is too long, cut short or not HTTP."""


def offered(head: bytes) -> list[str]:
    """The subprotocols an HTTP upgrade request offers, in order (every header line of them)."""
    found: list[str] = []
    for line in head.decode("latin-1").split("\r\n")[1:]:
        name, _, value = line.partition(":")
        if name.strip().lower() == _HEADER:
            found += [p.strip() for p in value.split(",") if p.strip()]
    return found


def _with_protocol(head: bytes, protocol: str) -> bytes:
    """`head` with its subprotocol header lines replaced by one naming `protocol`."""
    lines = head.decode("latin-1").split("\r\n")
    kept = [line for line in lines if line.partition(":")[0].strip().lower() != _HEADER]
    at = len(kept) - 2 if kept[-2:] == ["", ""] else len(kept)
    kept.insert(at, f"Sec-WebSocket-Protocol: {protocol}")
    return "\r\n".join(kept).encode("latin-1")


def translate_request(head: bytes) -> tuple[bytes, bool]:
    """The request head to pass on, and whether it was translated from the classic subprotocol."""
    protocols = offered(head)
    if CLASSIC in protocols and CURRENT not in protocols:
        return _with_protocol(head, CURRENT), True
    return head, False


def translate_response(head: bytes) -> bytes:
    """The server's answer for a classic client: the accepted subprotocol named as it asked."""
    return _with_protocol(head, CLASSIC) if CURRENT in offered(head) else head


def read_head(sock: socket.socket) -> tuple[bytes, bytes]:
    """The HTTP head (up to and including the blank line) and whatever bytes followed it."""
    data = b""
    while _END not in data:
        if len(data) > MAX_HANDSHAKE:
            raise HandshakeError(f"HTTP head longer than {MAX_HANDSHAKE} bytes")
        chunk = sock.recv(4096)
        if not chunk:
            raise HandshakeError("connection closed during the handshake")
        data += chunk
    end = data.index(_END) + len(_END)
    return data[:end], data[end:]


class SubprotocolFront(TcpRelay):
    """Relays Foxglove clients to the SDK's server on 127.0.0.1:`upstream`, translating the
    handshake of classic ones."""

    def __init__(self, host: str, port: int, upstream: int) -> None:
        """Bind now (port 0 picks a free one; see `port`)."""
        self.classic_clients = 0
        super().__init__(host, port, upstream)

    def _open(self, client: socket.socket) -> socket.socket:
        """Pass the client's handshake on (translated if classic) and the server's answer back."""
        request, early = read_head(client)
        request, classic = translate_request(request)
        server = self.connect_upstream()
        server.sendall(request + early)
        response, rest = read_head(server)
        client.sendall((translate_response(response) if classic else response) + rest)
        self.classic_clients += classic
        return server
