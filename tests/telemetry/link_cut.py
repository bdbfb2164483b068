"""A TCP relay on loopback whose link can be cut and mended, to drop a Zenoh session on purpose."""

from __future__ import annotations

import socket
import threading

from smlc_rover.consumers.tcp_relay import TcpRelay


class CuttableLink(TcpRelay):
    """Relays connections from its own 127.0.0.1 port to `target_port`; `cut()` closes them all
    and refuses new ones until `mend()`."""

    def __init__(self, target_port: int) -> None:
        self._up = threading.Event()
        self._up.set()
        super().__init__("127.0.0.1", 0, target_port)

    @property
    def endpoint(self) -> str:
        """The Zenoh endpoint to connect to instead of the target's."""
        return f"tcp/127.0.0.1:{self.port}"

    def _open(self, client: socket.socket) -> socket.socket:
        """Refuse (OSError) while the link is cut."""
        if not self._up.is_set():
            raise OSError("the link is cut")
        return self.connect_upstream()

    def cut(self) -> None:
        """Close every relayed connection and refuse new ones."""
        self._up.clear()
        self.drop_all()

    def mend(self) -> None:
        """Accept connections again."""
        self._up.set()
