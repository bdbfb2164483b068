"""A ground station that goes away stops costing the SITL work: released, nothing encoded for it."""

from __future__ import annotations

import socket

import pytest

from smlc_rover.mavlink.udp import Address, PinnedUdp
from smlc_rover.spin_wait import select_readable


def _closed_port() -> Address:
    """A loopback address nobody listens on (bound, then closed)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()


def test_only_a_socket_that_asks_hears_its_destination_refuse_and_is_not_left_readable() -> None:
    """The service's sockets (not asking) are told nothing, as before; an error about an
    address that is no longer the destination is no refusal."""
    asking = PinnedUdp("127.0.0.1", 0, True, 1, 1, report_refused=True)
    service = PinnedUdp("127.0.0.1", 0, True, 1, 1)
    try:
        for conn in (service, asking):
            conn.destination = _closed_port()
            conn.write(b"x")
        assert select_readable([asking.fd], 5.0) == [asking.fd]
        with pytest.raises(ConnectionRefusedError):
            asking.recv()
        assert select_readable([asking.fd, service.fd], 0.0) == []  # the error queue emptied
        assert service.recv() == b""
        asking.write(b"x")
        assert select_readable([asking.fd], 5.0) == [asking.fd]
        asking.destination = None  # released meanwhile
        assert asking.recv() == b""
        assert select_readable([asking.fd], 0.0) == []
    finally:
        asking.close()
        service.close()
