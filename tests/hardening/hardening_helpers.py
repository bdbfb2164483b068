"""Helpers of the hardening tests: a junk flood from many source ports, and its listeners.

Run as a script (`FloodProcess`), it floods from a process of its own, as an attacker would.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys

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


if __name__ == "__main__":
    kept = flood(int(sys.argv[1]), int(sys.argv[2]))
    print("sent", flush=True)
    sys.stdin.readline()
    print("answered" if received_anything(kept) else "silent", flush=True)
