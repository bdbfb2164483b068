"""Fixtures of the telemetry tests: an endpoint, a started Telemetry and a matched consumer."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from telemetry_helpers import PREFIX, VEHICLE, free_endpoint, started_telemetry

from smlc_rover.telemetry import Telemetry, TelemetrySubscriber
from smlc_rover.telemetry.zconfig import consumer_config


@pytest.fixture
def endpoint() -> str:
    return free_endpoint()


@pytest.fixture
def provided() -> dict[str, Any]:
    """What the status and params providers return; tests may change it between queries."""
    return {
        "status": {"state": "ACTIVE", "counters": {"steps": 42}, "version": "0.1.0"},
        "params": {"k": 1.25, "alpha": 3.5, "q": 0.5},
    }


@pytest.fixture
def telemetry(endpoint: str, provided: dict[str, Any]) -> Iterator[Telemetry]:
    tel = started_telemetry(endpoint, status=lambda: provided["status"], params=lambda: provided["params"])
    yield tel
    tel.close()


@pytest.fixture
def subscriber(endpoint: str, telemetry: Telemetry) -> Iterator[TelemetrySubscriber]:
    """A consumer of every vehicle under PREFIX, connected and matched by the publisher."""
    sub = TelemetrySubscriber(consumer_config([endpoint]), "*", PREFIX)
    assert sub.wait_alive(VEHICLE, timeout=5.0)
    assert sub.wait_until(lambda: telemetry.matched, timeout=5.0)
    yield sub
    sub.close()
