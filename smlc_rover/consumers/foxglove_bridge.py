"""`smlc-rover foxglove`: the Zenoh telemetry live over Foxglove's WebSocket protocol (foxglove-sdk).

Each vehicle's samples are split into signal groups, one JSON channel each
(`/{vehicle}/spacing`, `/control`, `/learning`, `/state`), plus its events on
`/{vehicle}/events`. Channels are advertised when a vehicle's first payload
arrives; vehicles coming and going are announced as server status messages.
The server binds 127.0.0.1 unless told otherwise.
"""

from __future__ import annotations

import foxglove
from foxglove import Channel, Context, Schema, StatusLevel

from smlc_rover import __version__
from smlc_rover.consumers.feed import Batch
from smlc_rover.consumers.schemas import (
    EVENT_SCHEMA_NAME,
    MESSAGE_ENCODING,
    SCHEMA_ENCODING,
    event_json_schema,
    schema_bytes,
)
from smlc_rover.telemetry.schema import SAMPLE_FIELDS, SCHEMA_VERSION, json_schema

EVENTS = "events"

# Every sample field but the header's schema and vehicle, each in exactly one group (plus time).
SIGNAL_GROUPS: dict[str, tuple[str, ...]] = {
    "spacing": ("time", "lead_position", "lead_speed", "lead_accel", "ego_position", "ego_speed",
                "ego_accel", "gap", "e", "e_dot", "e_ddot"),
    "control": ("time", "s", "u", "u_c", "u_n", "throttle", "saturated"),
    "learning": ("time", "k", "alpha", "q"),
    "state": ("time", "seq", "state", "regime", "step_latency_us"),
}


def group_schema(group: str) -> Schema:
    """The JSON schema of one signal group's messages (a subset of the sample's fields)."""
    fields = [f for f in SAMPLE_FIELDS if f.name in SIGNAL_GROUPS[group]]
    data = schema_bytes(json_schema(fields, title=f"smlc {group}"))
    return Schema(name=f"smlc.{group}.{SCHEMA_VERSION}", encoding=SCHEMA_ENCODING, data=data)


def topic(vehicle: str, group: str) -> str:
    """The Foxglove topic of one vehicle's signal group (or its events)."""
    return f"/{vehicle}/{group}"


class FoxgloveBridge:
    """A Foxglove WebSocket server fed with telemetry batches, in a context of its own."""

    def __init__(self, host: str, port: int) -> None:
        """Start the server (port 0 picks a free one; see `port`)."""
        self._context = Context()
        self._schemas = {group: group_schema(group) for group in SIGNAL_GROUPS}
        self._schemas[EVENTS] = Schema(name=EVENT_SCHEMA_NAME, encoding=SCHEMA_ENCODING,
                                       data=schema_bytes(event_json_schema()))
        self._channels: dict[str, Channel] = {}
        self._alive: frozenset[str] = frozenset()
        self.forwarded = 0
        self.host = host
        self.server = foxglove.start_server(name=f"smlc-rover {__version__}", host=host, port=port,
                                            context=self._context)

    @property
    def port(self) -> int:
        """The TCP port the server listens on."""
        return self.server.port

    def url(self) -> str:
        """The WebSocket URL to open in Foxglove (Open connection, Foxglove WebSocket)."""
        return f"ws://{self.host}:{self.port}"

    def forward(self, batch: Batch) -> None:
        """Log every sample on its groups' channels and every event; announce liveliness changes."""
        for sample in batch.samples:
            for group, names in SIGNAL_GROUPS.items():
                message = {name: sample.get(name) for name in names}
                self._channel(sample["vehicle"], group).log(message, log_time=batch.received_ns)
            self.forwarded += 1
        for event in batch.events:
            self._channel(event["vehicle"], EVENTS).log(event, log_time=batch.received_ns)
        self._announce(batch.alive)

    def _channel(self, vehicle: str, group: str) -> Channel:
        """The channel of `vehicle`'s `group`, advertised the first time it is needed."""
        name = topic(vehicle, group)
        if name not in self._channels:
            self._channels[name] = Channel(name, schema=self._schemas[group],
                                           message_encoding=MESSAGE_ENCODING,
                                           context=self._context, metadata={"vehicle": vehicle})
        return self._channels[name]

    def _announce(self, alive: frozenset[str]) -> None:
        """Status messages for vehicles whose liveliness token appeared or disappeared."""
        for vehicle in sorted(alive - self._alive):
            self.server.publish_status(f"{vehicle} online", StatusLevel.Info, id=vehicle)
        for vehicle in sorted(self._alive - alive):
            self.server.publish_status(f"{vehicle} offline", StatusLevel.Warning, id=vehicle)
        self._alive = alive

    def close(self) -> None:
        """Stop the server (clients are disconnected)."""
        self.server.stop()
