"""Helpers of the hardening tests: a junk flood from many source ports, and its listeners."""

from __future__ import annotations

import os
import socket

LISTENERS = 50  # flood sockets kept open to see whether anything is sent back to them


def flood(port: int, ports: int) -> list[socket.socket]:
    """Junk datagrams to `port`, each from a new source port; the last LISTENERS stay open."""
    kept: list[socket.socket] = []
    for i in range(ports):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.sendto(os.urandom(40), ("127.0.0.1", port))
        if i >= ports - LISTENERS:
            s.setblocking(False)
            kept.append(s)
        else:
            s.close()
    return kept


def received_anything(sockets: list[socket.socket]) -> bool:
    """Whether any of `sockets` got a datagram."""
    for s in sockets:
        try:
            s.recv(2048)
            return True
        except BlockingIOError:
            pass
    return False
