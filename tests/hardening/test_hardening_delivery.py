"""Issue 12, delivery at the control rate: a loop that cannot get the throttle out on time
fails the state (saying so) and stops feeding the systemd watchdog until it can again."""

from __future__ import annotations

import os
import socket
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager

from service_helpers import ScriptedVehicle, bound_port, service_config, wait_for

from smlc_rover.service.loop import ControlService
from smlc_rover.service.sdnotify import SdNotifier

STALL = 0.3
"""How long a CPU hog holds the interpreter at a time: the loop runs only between its turns."""


@contextmanager
def starved() -> Iterator[None]:
    """A busy thread that takes the interpreter for STALL seconds whenever it gets it, as a
    process starved by a flood or a runaway neighbour would see the world."""
    stop, interval = threading.Event(), sys.getswitchinterval()
    hog = threading.Thread(target=lambda: [None for _ in iter(stop.is_set, True)], daemon=True)
    sys.setswitchinterval(STALL)
    hog.start()
    try:
        yield
    finally:
        stop.set()
        hog.join()
        sys.setswitchinterval(interval)


def watchdogs(server: socket.socket) -> int:
    """WATCHDOG=1 datagrams received so far."""
    count = 0
    while True:
        try:
            count += server.recv(4096) == b"WATCHDOG=1"
        except BlockingIOError:
            return count


def test_late_throttle_fails_safe_and_starves_the_watchdog(tmp_path):
    path = str(tmp_path / "notify")
    server = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    server.bind(path)
    server.setblocking(False)
    env = {"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "2000000", "WATCHDOG_PID": str(os.getpid())}
    service = ControlService(service_config(0, "telemetry.enabled=false"),
                             notifier=SdNotifier(env))
    thread = threading.Thread(target=service.run, daemon=True)
    thread.start()
    vehicle = ScriptedVehicle(bound_port(service)).start()
    try:
        assert wait_for(lambda: service.state.value == "ACTIVE", 10.0)
        assert wait_for(lambda: watchdogs(server) > 0, 3.0)  # fed while on time (every 1 s)
        with starved():
            assert wait_for(lambda: service.counters["throttle_late"] >= 1, 20.0)
            watchdogs(server)  # what went out up to the first late step
            late = service.counters["throttle_late"]
            assert wait_for(lambda: service.counters["throttle_late"] >= late + 2, 20.0)
            assert service.state.value == "FAILSAFE"
            assert watchdogs(server) == 0  # not fed while the throttle is late
        assert wait_for(lambda: watchdogs(server) > 0, 5.0)  # on time again: fed again
        assert wait_for(lambda: service.state.value == "ACTIVE", 10.0)
    finally:
        service.stop()
        thread.join(timeout=5)
        vehicle.close()
        server.close()
