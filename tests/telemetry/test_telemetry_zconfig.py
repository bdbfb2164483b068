"""Zenoh configs: the shipped peer file equals the embedded default; the client file parses."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import zenoh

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


def test_shipped_client_file_is_a_client_of_a_router():
    client = zenoh.Config.from_file(str(CONFIG_DIR / "zenoh-client.json5"))
    assert json.loads(client.get_json("mode")) == "client"
    assert json.loads(client.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(client.get_json("scouting/multicast/enabled")) is False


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
