"""The one place that probes for a free loopback port.

Whatever can bind port 0 and report what it got does that instead: the service's and
the SITL's MAVLink links (`udpin:127.0.0.1:0`, VehicleLink.local_address, the SITL's
READY line). A probe is for the listeners that cannot report their port: a Zenoh
session's TCP listener, ArduPilot's serial ports, a TCP MAVLink listener in a test.
"""

from __future__ import annotations

import socket


def free_port(kind: int = socket.SOCK_DGRAM, preferred: int | None = None) -> int:
    """A 127.0.0.1 port of `kind` that is free now (the preferred one if it is)."""
    for port in ((preferred,) if preferred else ()) + (0,):
        with socket.socket(socket.AF_INET, kind) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as listeners do
            try:
                probe.bind(("127.0.0.1", port))
            except OSError:
                continue
            return probe.getsockname()[1]
    raise OSError("no free loopback port")
