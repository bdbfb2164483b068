"""Shared helpers of the telemetry tests: loopback endpoints, a sample with every field, a run."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable
from typing import Any

from smlc_rover.ports import free_port
from smlc_rover.telemetry import Telemetry
from smlc_rover.telemetry.history import PublisherHistory
from smlc_rover.telemetry.schema import SAMPLE_FIELDS
from smlc_rover.telemetry.zconfig import peer_config

HEADER = {"schema", "seq", "vehicle"}
VEHICLE = "rover7"
PREFIX = "test/smlc"


def free_endpoint() -> str:
    """A Zenoh TCP listen endpoint on 127.0.0.1 (a Zenoh listener cannot report its port)."""
    return f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}"


def full_sample(step: int = 0) -> dict[str, Any]:
    """A sample with every non-header field of the schema set to a distinct, valid value."""
    sample: dict[str, Any] = {}
    for index, field in enumerate(SAMPLE_FIELDS):
        if field.name in HEADER:
            continue
        if field.choices:
            sample[field.name] = field.choices[-1]
        elif field.type == "boolean":
            sample[field.name] = step % 2 == 1
        elif field.type == "string":
            sample[field.name] = f"{field.name}-{step}"
        else:
            sample[field.name] = step + index / 100
    return sample


STEP_S = 0.01  # a step of vehicle time, as the paper's control period
START_UP = (
    {"kind": "transition", "from_state": None, "to_state": "WAITING", "reason": "started"},
    {"kind": "transition", "from_state": "WAITING", "to_state": "ACTIVE", "reason": "armed"},
    {"kind": "log", "level": "info", "message": "lead acquired"},
)


def stuck_status_provider() -> tuple[threading.Event, threading.Event, Callable[[], dict]]:
    """A status provider that blocks the telemetry worker: `entered` is set once a query
    reaches it, and it answers when `release` is set (or after 5 s)."""
    entered, release = threading.Event(), threading.Event()

    def stuck_status() -> dict:
        entered.set()
        release.wait(5.0)
        return {"state": "ACTIVE"}

    return entered, release, stuck_status


def started_telemetry(endpoint: str, **options: Any) -> Telemetry:
    """VEHICLE's Telemetry under PREFIX, a peer listening on `endpoint`, started; `options`
    are the constructor's."""
    tel = Telemetry(PREFIX, VEHICLE, zenoh_config=peer_config([endpoint]), **options)
    assert tel.start(), tel.error
    return tel


def start_run(endpoint: str, history: PublisherHistory | None = None) -> Telemetry:
    """A service's telemetry that has just started on `endpoint`: its start-up events are out."""
    tel = started_telemetry(endpoint, queue_size=4096, history=history)
    for event in START_UP:
        assert tel.publish_event({**event, "time": 0.0})
    return tel


def drive(tel: Telemetry, first: int, steps: int, timeout: float = 10.0) -> None:
    """Publish steps `first` .. `first + steps - 1` (STEP_S of vehicle time each) and wait until
    the worker has put them all."""
    target = tel.published + steps
    for step in range(first, first + steps):
        assert tel.publish_sample({**full_sample(step), "time": step * STEP_S})
    deadline = time.monotonic() + timeout
    while tel.published < target:
        assert time.monotonic() < deadline, tel.stats()
        time.sleep(0.005)
