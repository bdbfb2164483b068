"""Helpers of the hardening tests: a junk flood from many source ports, and its listeners;
a flood of full datagrams from one port.

Run as a script (`FloodProcess`, `OnePortFlood`), it floods from a process of its own, as an
attacker would.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time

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


def heartbeat_datagram() -> bytes:
    """1386 bytes of unsigned MAVLink 2 heartbeats of system 1, component 1 (the red team's):
    each frame is well formed, so everything read of them is parsed to the end."""
    import smlc_rover  # noqa: F401  (MAVLINK20=1 before pymavlink)

    # isort: split
    from pymavlink import mavutil

    mav = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    one = bytes(mav.heartbeat_encode(10, 3, 0x81, 0, 4).pack(mav))
    return one * (1400 // len(one))


def one_port_flood(port: int, seconds: float) -> int:
    """heartbeat_datagram() to `port` from one source port as fast as it goes for `seconds`;
    how many were sent."""
    data, sent = heartbeat_datagram(), 0
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            for _ in range(50):
                try:
                    s.sendto(data, ("127.0.0.1", port))
                    sent += 1
                except OSError:  # the loopback queue is full for a moment
                    pass
            time.sleep(0.0005)
    return sent


class OnePortFlood:
    """`one_port_flood` from another process (see FloodProcess)."""

    def __init__(self, port: int, seconds: float) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, __file__, "one-port", str(port), str(seconds)], stdout=subprocess.PIPE, text=True
        )

    def wait(self, timeout: float) -> int:
        """Block until the flood is over; how many datagrams it sent."""
        out, _ = self.proc.communicate(timeout=timeout)
        return int(out.strip())


class FloodProcess:
    """`flood` from another process: the test's threads (an in-process service among them)
    do not share an interpreter lock with it, so what slows the service is the flood itself."""

    def __init__(self, port: int, ports: int) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, __file__, str(port), str(ports)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )

    def wait_sent(self) -> bool:
        """Block until every datagram has left (the script says so); False if it died first."""
        assert self.proc.stdout is not None
        return self.proc.stdout.readline() == "sent\n"

    def answered(self) -> bool:
        """Whether anything came back to the listeners; ends the process."""
        out, _ = self.proc.communicate("check\n", timeout=30)
        return out.strip() != "silent"


if __name__ == "__main__" and sys.argv[1] == "one-port":
    print(one_port_flood(int(sys.argv[2]), float(sys.argv[3])), flush=True)
elif __name__ == "__main__":
    kept = flood(int(sys.argv[1]), int(sys.argv[2]))
    print("sent", flush=True)
    sys.stdin.readline()
    print("answered" if received_anything(kept) else "silent", flush=True)
