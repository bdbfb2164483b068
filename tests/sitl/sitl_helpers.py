"""Helpers for sitl tests: an endpoint in a thread on a free loopback port, pymavlink peers."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import pytest

import sitl  # noqa: F401  (selects MAVLink 2: must come before pymavlink)

# isort: split
from pymavlink import mavutil

from sitl.background import run_in_thread
from sitl.config import load_config
from sitl.endpoint import Endpoint

mavlink = mavutil.mavlink
assert mavlink.WIRE_PROTOCOL_VERSION == "2.0", "pymavlink was imported before sitl"


@dataclass
class Running:
    """An endpoint running in a thread, and the loopback port its first link listens on."""

    endpoint: Endpoint
    thread: threading.Thread
    errors: list[BaseException]
    """What `run` raised, if it did."""

    @property
    def port(self) -> int:
        return self.endpoint.links[0].local_port

    def client(self, sysid: int = 255, compid: int = 190) -> mavutil.mavfile:
        """A pymavlink peer that has announced itself with a HEARTBEAT."""
        conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{self.port}", source_system=sysid, source_component=compid
        )
        announce(conn)
        return conn


def announce(conn: mavutil.mavfile) -> None:
    """Send a ground station's HEARTBEAT (from the GCS id, it proves the sender to a link)."""
    conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)


@pytest.fixture
def start_sitl() -> Iterator[Callable[..., Running]]:
    """start_sitl("key=value", ...) runs an endpoint with those overrides on udpin port 0."""
    started: list[Running] = []

    def start(*overrides: str) -> Running:
        config = load_config(None, ['link.mavlink=["udpin:127.0.0.1:0"]', *overrides])
        endpoint = Endpoint(config)
        thread, errors = run_in_thread(endpoint)  # what it raised, for the test to assert on
        started.append(Running(endpoint, thread, errors))
        return started[-1]

    yield start
    for running in started:
        running.endpoint.stop()
        running.thread.join(5)
        running.endpoint.close()


def wait_for(
    conn: mavutil.mavfile,
    kind: str,
    sysid: int | None = 1,
    where: Callable[[mavlink.MAVLink_message], bool] = lambda m: True,
    timeout: float = 10.0,
) -> mavlink.MAVLink_message:
    """The next `kind` message from `sysid` that satisfies `where`; fails after `timeout` (a
    generous default: it only detects a message that never comes, on a loaded runner too)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = conn.recv_match(type=kind, blocking=True, timeout=deadline - time.monotonic())
        if msg is not None and (sysid is None or msg.get_srcSystem() == sysid) and where(msg):
            return msg
    raise AssertionError(f"no {kind} from system {sysid} within {timeout} s")


def command(conn: mavutil.mavfile, cmd: int, *params: float, target: int = 1) -> int:
    """COMMAND_LONG to `target`; the result of its COMMAND_ACK."""
    p = (list(params) + [0.0] * 7)[:7]
    conn.mav.command_long_send(target, 1, cmd, 0, *p)
    ack = wait_for(conn, "COMMAND_ACK", target, lambda m: m.command == cmd)
    return ack.result


def arm_manual(conn: mavutil.mavfile) -> None:
    """MANUAL mode and armed, both acknowledged."""
    assert command(conn, mavlink.MAV_CMD_DO_SET_MODE, 1, 0) == mavlink.MAV_RESULT_ACCEPTED
    assert command(conn, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED


def until(condition: Callable[[], bool], timeout: float = 10.0) -> bool:
    """Poll `condition` until true or `timeout`; its last value."""
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.01)
    return condition()
