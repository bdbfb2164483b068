"""Zenoh configs: the shipped peer file equals the embedded default; the client file parses."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
import zenoh
from telemetry_helpers import free_endpoint

from smlc_rover.telemetry.zconfig import (
    DEFAULT_ENDPOINT,
    ZenohConfigError,
    consumer_config,
    load_config,
    peer_config,
)

CONFIG_DIR = Path(__file__).resolve().parents[2] / "config"


def settings(config: zenoh.Config) -> dict:
    """Every setting of a config as plain data (zenoh renders the full tree as JSON)."""
    return json.loads(str(config))


def test_shipped_peer_file_agrees_with_the_embedded_default():
    shipped = zenoh.Config.from_file(str(CONFIG_DIR / "zenoh-peer.json5"))
    assert settings(shipped) == settings(peer_config())


def test_default_stays_on_loopback_without_multicast():
    config = peer_config()
    assert json.loads(config.get_json("listen/endpoints")) == [DEFAULT_ENDPOINT]
    assert DEFAULT_ENDPOINT.startswith("tcp/127.0.0.1:")
    assert json.loads(config.get_json("scouting/multicast/enabled")) is False
    consumer = consumer_config()
    assert json.loads(consumer.get_json("listen/endpoints")) == []
    assert json.loads(consumer.get_json("connect/endpoints")) == [DEFAULT_ENDPOINT]


def test_shipped_client_file_reaches_a_router_that_starts_after_it():
    client = zenoh.Config.from_file(str(CONFIG_DIR / "zenoh-client.json5"))
    assert json.loads(client.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(client.get_json("listen/endpoints")) == []  # it opens no listener
    assert json.loads(client.get_json("scouting/multicast/enabled")) is False
    endpoint = free_endpoint()
    client.insert_json5("connect/endpoints", json.dumps([endpoint]))
    received: list[bytes] = []
    with zenoh.open(client) as rover:  # no router yet: it opens all the same
        router_config = zenoh.Config()
        router_config.insert_json5("mode", '"router"')
        router_config.insert_json5("listen/endpoints", json.dumps([endpoint]))
        router_config.insert_json5("scouting/multicast/enabled", "false")
        with zenoh.open(router_config) as router:
            router.declare_subscriber("late/**", lambda s: received.append(s.payload.to_bytes()))
            publisher = rover.declare_publisher("late/router")
            deadline = time.monotonic() + 20.0
            while not received and time.monotonic() < deadline:
                publisher.put(b"telemetry")  # until the rover's retry reaches the router
                time.sleep(0.05)
    assert received and received[0] == b"telemetry"


def test_load_config_passes_through_or_reads_files(tmp_path: Path):
    default = peer_config()
    assert load_config(None, default) is default
    given = consumer_config()
    assert load_config(given, default) is given
    path = tmp_path / "z.json5"
    path.write_text("{ mode: 'client', connect: { endpoints: ['tcp/127.0.0.1:7999'] } }")
    assert json.loads(load_config(path, default).get_json("mode")) == "client"


def test_load_config_names_the_bad_file(tmp_path: Path):
    with pytest.raises(ZenohConfigError, match="missing.json5.*does not exist"):
        load_config(tmp_path / "missing.json5", peer_config())
    bad = tmp_path / "bad.json5"
    bad.write_text("{ mode: 'sideways' }")
    with pytest.raises(ZenohConfigError, match="bad.json5.*is invalid"):
        load_config(bad, peer_config())
