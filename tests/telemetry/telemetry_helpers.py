"""Shared helpers of the telemetry tests: loopback endpoints and a sample with every field."""

from __future__ import annotations

import socket
from typing import Any

from smlc_rover.ports import free_port
from smlc_rover.telemetry.schema import SAMPLE_FIELDS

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
