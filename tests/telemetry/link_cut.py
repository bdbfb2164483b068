"""A TCP relay on loopback whose link can be cut and mended, to drop a Zenoh session on purpose."""

from __future__ import annotations

import socket
import threading


class CuttableLink:
    """Relays connections from its own 127.0.0.1 port to `target_port`; `cut()` closes them all
    and refuses new ones until `mend()`."""

    def __init__(self, target_port: int) -> None:
        self._target = ("127.0.0.1", target_port)
        self._listener = socket.create_server(("127.0.0.1", 0))
        self.port: int = self._listener.getsockname()[1]
        self._up = threading.Event()
        self._up.set()
        self._lock = threading.Lock()
        self._sockets: list[socket.socket] = []
        threading.Thread(target=self._accept, name="link-accept", daemon=True).start()

    @property
    def endpoint(self) -> str:
        """The Zenoh endpoint to connect to instead of the target's."""
        return f"tcp/127.0.0.1:{self.port}"

    def _accept(self) -> None:
        """Relay each accepted connection while the link is up; close it at once while cut."""
        while True:
            try:
                client, _ = self._listener.accept()
            except OSError:
                return
            if not self._up.is_set():
                client.close()
                continue
            try:
                server = socket.create_connection(self._target)
            except OSError:
                client.close()
                continue
            with self._lock:
                self._sockets += [client, server]
            for source, sink in ((client, server), (server, client)):
                threading.Thread(target=_pipe, args=(source, sink), daemon=True).start()

    def cut(self) -> None:
        """Close every relayed connection and refuse new ones."""
        self._up.clear()
        with self._lock:
            sockets, self._sockets = self._sockets, []
        for sock in sockets:
            _shut(sock)

    def mend(self) -> None:
        """Accept connections again."""
        self._up.set()

    def close(self) -> None:
        """Cut the link and stop listening."""
        self.cut()
        self._listener.close()


def _shut(sock: socket.socket) -> None:
    """Shut a socket down both ways, ignoring one already closed."""
    try:
        sock.shutdown(socket.SHUT_RDWR)
    except OSError:
        pass


def _pipe(source: socket.socket, sink: socket.socket) -> None:
    """Copy bytes from `source` to `sink` until either side closes, then shut both."""
    try:
        while data := source.recv(65536):
            sink.sendall(data)
    except OSError:
        pass
    _shut(source)
    _shut(sink)
