"""A TCP relay on threads: each connection accepted on one address is copied byte for byte to
another on loopback. Subclasses decide how a connection opens (a handshake to translate, a
link to refuse)."""

from __future__ import annotations

import socket
import threading

CONNECT_TIMEOUT_S = 10.0  # connecting upstream, and whatever `_open` exchanges first


class TcpRelay:
    """Listens on `host:port` and relays every connection to 127.0.0.1:`upstream`."""

    def __init__(self, host: str, port: int, upstream: int) -> None:
        """Bind now (port 0 picks a free one; see `port`), relay from background threads."""
        self.upstream = upstream
        self._listener = socket.create_server((host, port))
        self.port: int = self._listener.getsockname()[1]
        self._lock = threading.Lock()
        self._open_sockets: set[socket.socket] = set()
        self._closed = False
        threading.Thread(target=self._accept, name="tcp-relay", daemon=True).start()

    def _accept(self) -> None:
        """Hand each connection to a thread of its own until the listener closes."""
        while True:
            try:
                client, _ = self._listener.accept()
            except OSError:
                return
            threading.Thread(target=self._serve, args=(client,), name="tcp-relay-conn", daemon=True).start()

    def track(self, sock: socket.socket) -> bool:
        """Remember `sock` so that close() ends it; False (and close it) if already closing."""
        with self._lock:
            if not self._closed:
                self._open_sockets.add(sock)
                return True
        sock.close()
        return False

    def connect_upstream(self) -> socket.socket:
        """A tracked connection to the upstream port (OSError if it cannot be made)."""
        server = socket.create_connection(("127.0.0.1", self.upstream), timeout=CONNECT_TIMEOUT_S)
        if not self.track(server):
            raise OSError("the relay is closing")
        return server

    def _open(self, client: socket.socket) -> socket.socket:
        """The upstream connection for `client`, once what comes first has been exchanged."""
        return self.connect_upstream()

    def _serve(self, client: socket.socket) -> None:
        """Open the connection, then relay both ways until either side closes."""
        if not self.track(client):
            return
        try:
            client.settimeout(CONNECT_TIMEOUT_S)
            server = self._open(client)
        except (OSError, ValueError):
            self.drop(client)
            return
        client.settimeout(None)
        server.settimeout(None)
        threading.Thread(target=self._pipe, args=(server, client), daemon=True).start()
        self._pipe(client, server)

    def _pipe(self, source: socket.socket, sink: socket.socket) -> None:
        """Copy bytes from `source` to `sink` until either side closes, then drop both."""
        try:
            while data := source.recv(65536):
                sink.sendall(data)
        except OSError:
            pass
        self.drop(source)
        self.drop(sink)

    def drop(self, sock: socket.socket) -> None:
        """Shut `sock` down (waking its reader) and close it; forget it."""
        with self._lock:
            self._open_sockets.discard(sock)
        try:
            sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        sock.close()

    def drop_all(self) -> None:
        """End every relayed connection (the listener stays)."""
        with self._lock:
            sockets = list(self._open_sockets)
        for sock in sockets:
            self.drop(sock)

    def close(self) -> None:
        """Stop listening and end every relayed connection."""
        with self._lock:
            self._closed = True
        self._listener.close()
        self.drop_all()
