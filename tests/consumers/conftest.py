"""Fixtures of the consumer tests: a loopback endpoint, a started publisher, a consumer config file."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from consumer_helpers import PREFIX, VEHICLE, consumer_config_file, free_endpoint

from smlc_rover.telemetry import Telemetry
from smlc_rover.telemetry.zconfig import peer_config


@pytest.fixture
def endpoint() -> str:
    return free_endpoint()


@pytest.fixture
def telemetry(endpoint: str) -> Iterator[Telemetry]:
    """The service side: a real publisher of VEHICLE under PREFIX, listening on `endpoint`."""
    tel = Telemetry(PREFIX, VEHICLE, zenoh_config=peer_config([endpoint]), queue_size=4096)
    assert tel.start(), tel.error
    yield tel
    tel.close()


@pytest.fixture
def zconf(tmp_path: Path, endpoint: str) -> Path:
    """A consumer's Zenoh config file connecting to `endpoint`."""
    return consumer_config_file(tmp_path, endpoint)
