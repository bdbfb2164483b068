"""Zenoh session configs: the embedded peer-on-loopback default, the consumer default, user files.

The default keeps everything on loopback: multicast scouting off and an explicit
`tcp/127.0.0.1` listener (a peer left on its default `tcp/[::]:0` would bind
every interface). `config/zenoh-peer.json5` ships the same settings as a file.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import zenoh

DEFAULT_PORT = 7447
DEFAULT_ENDPOINT = f"tcp/127.0.0.1:{DEFAULT_PORT}"
_CONNECT_RETRY = {"period_init_ms": 200, "period_max_ms": 2000}

ConfigSource = zenoh.Config | str | os.PathLike[str] | None


class ZenohConfigError(ValueError):
    """A Zenoh config file or value is unusable; the message names the file."""


def peer_config_dict(
    listen: Sequence[str] = (DEFAULT_ENDPOINT,), connect: Sequence[str] = ()
) -> dict[str, Any]:
    """The settings of a peer with explicit endpoints and multicast scouting off."""
    connect_section: dict[str, Any] = {"endpoints": list(connect)}
    if connect:
        connect_section["retry"] = dict(_CONNECT_RETRY)
    return {
        "mode": "peer",
        "listen": {"endpoints": list(listen)},
        "connect": connect_section,
        "scouting": {"multicast": {"enabled": False}},
    }


def peer_config(listen: Sequence[str] = (DEFAULT_ENDPOINT,), connect: Sequence[str] = ()) -> zenoh.Config:
    """A zenoh.Config for `peer_config_dict(listen, connect)`; the service's default."""
    return zenoh.Config.from_json5(json.dumps(peer_config_dict(listen, connect)))


def consumer_config(connect: Sequence[str] = (DEFAULT_ENDPOINT,)) -> zenoh.Config:
    """A peer that listens nowhere and connects to the service (the consumers' default)."""
    return peer_config(listen=(), connect=connect)


def load_config(source: ConfigSource, default: zenoh.Config) -> zenoh.Config:
    """`source` as a zenoh.Config: itself, a JSON5 file read with Config.from_file, or `default`."""
    if source is None:
        return default
    if isinstance(source, zenoh.Config):
        return source
    path = Path(source)
    if not path.is_file():
        raise ZenohConfigError(f"zenoh config file {str(path)!r} does not exist")
    try:
        return zenoh.Config.from_file(str(path))
    except Exception as exc:  # zenoh raises ZError for syntax and schema faults alike
        raise ZenohConfigError(f"zenoh config file {str(path)!r} is invalid: {exc}") from exc


def connect_endpoints(source: ConfigSource) -> tuple[str, ...]:
    """The endpoints a Zenoh config (a file, a Config or None) connects to, so another
    publisher can join the same network (e.g. the demo's SITL beside its service)."""
    if source is None:
        return ()
    endpoints = json.loads(load_config(source, zenoh.Config()).get_json("connect/endpoints"))
    if isinstance(endpoints, dict):  # per mode: {"router": [...], "peer": [...]}
        return tuple(e for per_mode in endpoints.values() for e in per_mode)
    return tuple(endpoints)
