"""Helpers of the MAVLink tests: plain pymavlink peers, polling."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import smlc_rover  # noqa: F401  (first: sets MAVLINK20=1 before pymavlink.mavutil is imported)

# isort: split
from pymavlink import mavutil

from smlc_rover.mavlink import VehicleLink

mavlink = mavutil.mavlink
VEHICLE, LEAD = 1, 2


class Peer:
    """A plain pymavlink connection sending to the link under test, as `system`/`component`."""

    def __init__(self, port: int, system: int, component: int = 1) -> None:
        self.port = port
        self.conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=system, source_component=component
        )
        self.mav = self.conn.mav

    def send(self, msg: Any) -> None:
        """Send one message (built with self.mav.<name>_encode)."""
        self.mav.send(msg)

    def raw(self, data: bytes) -> None:
        """Send raw bytes as one datagram from this peer's socket."""
        self.conn.port.sendto(data, ("127.0.0.1", self.port))

    def collect(self, mtype: str, count: int = 1, timeout: float = 10.0) -> list[Any]:
        """Messages of `mtype` received until `count` arrived or `timeout` passed (a generous
        default for what must come; a check that nothing comes gives its own short one)."""
        found: list[Any] = []
        deadline = time.monotonic() + timeout
        while len(found) < count and time.monotonic() < deadline:
            msg = self.conn.recv_match(type=mtype, blocking=True, timeout=0.05)
            if msg is not None:
                found.append(msg)
        return found

    def close(self) -> None:
        self.conn.close()


def poll_until(link: VehicleLink, predicate: Callable[[list[Any]], bool], timeout: float = 2.0) -> list[Any]:
    """Poll `link` until the events gathered so far satisfy `predicate` (or time runs out)."""
    events: list[Any] = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        events.extend(link.poll())
        if predicate(events):
            break
        time.sleep(0.002)
    return events


def same(a: Any, b: Any) -> bool:
    """Equal values of the same types, NaN equal to NaN, messages and headers by their fields
    (what two MAVLink decoders must agree on)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, mavlink.MAVLink_message | mavlink.MAVLink_header):
        return same(vars(a), vars(b))
    return bool(a == b)
