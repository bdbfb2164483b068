"""Issue 12, delivery at the control rate: a loop that cannot get the throttle out on time
fails the state (saying so) and stops feeding the systemd watchdog until it can again."""

from __future__ import annotations

import os
import re
import signal
import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

from process_helpers import Cli
from service_helpers import ScriptedVehicle, wait_for

STOPPED, RUNNING = 0.7, 0.05
"""The starved service's duty cycle [s]: stopped longer than failsafe.delivery_timeout
(0.5 s), running far less than the watchdog interval (1 s)."""
WATCHDOG_USEC = 2_000_000  # systemd's WatchdogSec=2: WATCHDOG=1 every second


@contextmanager
def starved(pid: int) -> Iterator[None]:
    """SIGSTOP/SIGCONT the process in a duty cycle, as a flood or a runaway neighbour that
    leaves it the CPU now and then would."""
    stop = threading.Event()

    def cycle() -> None:
        while not stop.is_set():
            os.kill(pid, signal.SIGSTOP)
            stop.wait(STOPPED)
            os.kill(pid, signal.SIGCONT)
            stop.wait(RUNNING)

    thread = threading.Thread(target=cycle, daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()
        os.kill(pid, signal.SIGCONT)


def watchdogs(server: socket.socket) -> int:
    """WATCHDOG=1 datagrams received so far (each datagram may carry several lines)."""
    count = 0
    while True:
        try:
            count += b"WATCHDOG=1" in server.recv(4096).split(b"\n")
        except BlockingIOError:
            return count


def test_late_throttle_fails_safe_and_starves_the_watchdog(tmp_path):
    path = str(tmp_path / "notify")
    server = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    server.bind(path)
    server.setblocking(False)
    config = tmp_path / "rover.toml"
    config.write_text('[mavlink]\nendpoint = "udpin:127.0.0.1:0"\n[telemetry]\nenabled = false\n')
    env = {**os.environ, "NOTIFY_SOCKET": path, "WATCHDOG_USEC": str(WATCHDOG_USEC)}
    with Cli("run", "--config", config, watch="stderr", env=env) as service:
        line = service.wait_line(lambda text: "waiting for vehicle" in text, timeout=30)
        vehicle = ScriptedVehicle(int(re.search(r"bound 127\.0\.0\.1:(\d+)", line)[1])).start()
        try:
            service.wait_line(lambda text: "-> ACTIVE" in text, timeout=30)
            assert wait_for(lambda: watchdogs(server) > 0, 3.0)  # fed while on time
            with starved(service.proc.pid):
                late = service.wait_line(lambda text: "throttle not delivered" in text, 30)
                assert "-> FAILSAFE: throttle not delivered for" in late
                watchdogs(server)  # what went out before the first late step
                deadline = time.monotonic() + 4.0  # four watchdog intervals
                while time.monotonic() < deadline:
                    assert watchdogs(server) == 0  # not fed while the throttle is late
                    time.sleep(0.05)
            assert wait_for(lambda: watchdogs(server) > 0, 5.0)  # on time again: fed again
            service.wait_line(lambda text: "-> ACTIVE" in text, timeout=30)
        finally:
            vehicle.close()
    server.close()
