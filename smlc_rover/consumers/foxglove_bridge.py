"""`smlc-rover foxglove`: the Zenoh telemetry live over Foxglove's WebSocket protocol (foxglove-sdk).

Each vehicle's samples are split into signal groups, one JSON channel each
(`/{vehicle}/spacing`, `/control`, `/learning`, `/state`), plus its events on
`/{vehicle}/events`. A vehicle's channels are advertised as soon as its
liveliness token is seen (or its first payload arrives, for a publisher without
one), and its payloads are held for a grace period then, so a client connected
early has subscribed before they flow (the feed may bring the run's cache in one
burst right away). Vehicles
coming and going, and samples lost in transit, are server status messages.

The SDK sends a message only to the clients subscribed when it is logged, and
has no way to address one client, so the bridge keeps what a newcomer needs and
sends it again: the status messages when a client first subscribes to anything,
and the vehicle's events of its current run (up to `replay_events`) when a client
subscribes to its events channel. Clients already subscribed receive those again
too; an event's `seq` tells a repeat. Both are sent by `forward` (the consumer's thread, at its
next poll), never from the SDK's callback thread. The server binds 127.0.0.1 unless told
otherwise; a front (subprotocol_front.py) admits clients of the classic
subprotocol as well as the SDK's.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

import foxglove
from foxglove import Channel, Context, Schema, StatusLevel
from foxglove.websocket import ChannelView, Client, ServerListener

from smlc_rover import __version__
from smlc_rover.consumers.feed import Batch
from smlc_rover.consumers.foxglove_defaults import BACKLOG, GRACE_S, REPLAY_EVENTS
from smlc_rover.consumers.schemas import (
    EVENT_SCHEMA_NAME,
    MESSAGE_ENCODING,
    SCHEMA_ENCODING,
    event_json_schema,
    schema_bytes,
)
from smlc_rover.consumers.subprotocol_front import SubprotocolFront
from smlc_rover.telemetry.schema import SAMPLE_FIELDS, SCHEMA_VERSION, json_schema

EVENTS = "events"
_SAMPLE = "sample"

# Every sample field but the header's schema and vehicle, each in exactly one group (plus time).
SIGNAL_GROUPS: dict[str, tuple[str, ...]] = {
    "spacing": (
        "time",
        "lead_position",
        "lead_speed",
        "lead_accel",
        "ego_position",
        "ego_speed",
        "ego_accel",
        "gap",
        "e",
        "e_dot",
        "e_ddot",
    ),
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


@dataclass
class _Vehicle:
    """What the bridge keeps of one vehicle: its current run's events, its latest statuses, and
    its payloads held until `release_ns` (Unix ns), while clients subscribe to its new channels."""

    release_ns: int
    events: list[dict[str, Any]] = field(default_factory=list)
    statuses: dict[str, tuple[str, StatusLevel]] = field(default_factory=dict)
    held: list[tuple[str, dict[str, Any], int]] = field(default_factory=list)


class FoxgloveBridge(ServerListener):
    """A Foxglove WebSocket server fed with telemetry batches, in a context of its own."""

    def __init__(
        self,
        host: str,
        port: int,
        *,
        classic: bool = True,
        replay_events: int = REPLAY_EVENTS,
        backlog: int = BACKLOG,
        grace_s: float = GRACE_S,
    ) -> None:
        """Start the server (port 0 picks a free one; see `port`); with `classic`, behind a front
        that also admits `foxglove.websocket.v1` clients. A vehicle's payloads are held for
        `grace_s` after its channels are first advertised, so that connected clients subscribe
        before they flow (a consumer joining gets the run's cache at once)."""
        self._context = Context()
        self._schemas = {group: group_schema(group) for group in SIGNAL_GROUPS}
        self._schemas[EVENTS] = Schema(
            name=EVENT_SCHEMA_NAME, encoding=SCHEMA_ENCODING, data=schema_bytes(event_json_schema())
        )
        self._channels: dict[str, Channel] = {}
        self._vehicles: dict[str, _Vehicle] = {}
        self._clients: set[int] = set()
        self._subscribed: deque[tuple[int, str]] = deque()  # (client id, topic), from the SDK
        self._alive: frozenset[str] = frozenset()
        self._replay_events = replay_events
        self._grace_ns = round(grace_s * 1e9)
        self.forwarded = 0
        self.host = host
        self.server = foxglove.start_server(
            name=f"smlc-rover {__version__}",
            host="127.0.0.1" if classic else host,
            port=0 if classic else port,
            context=self._context,
            server_listener=self,
            message_backlog_size=backlog,
        )
        try:
            self.front = SubprotocolFront(host, port, self.server.port) if classic else None
        except OSError:
            self.server.stop()
            raise

    @property
    def topics(self) -> frozenset[str]:
        """The topics advertised so far (every channel of every vehicle seen)."""
        return frozenset(self._channels)

    @property
    def port(self) -> int:
        """The TCP port clients connect to."""
        return self.front.port if self.front is not None else self.server.port

    def url(self) -> str:
        """The WebSocket URL to open in Foxglove (Open connection, Foxglove WebSocket)."""
        return f"ws://{self.host}:{self.port}"

    def forward(self, batch: Batch) -> None:
        """Welcome new subscribers, advertise newly seen vehicles, log every sample on its groups'
        channels and every event, and announce liveliness changes and losses."""
        now = batch.received_ns
        self._welcome()
        for name in sorted(batch.alive - self._alive):
            self._vehicle(name, now)
        for kind, items in ((_SAMPLE, batch.samples), (EVENTS, batch.events)):
            for item in items:
                self._vehicle(item["vehicle"], now).held.append((kind, item, now))
        for vehicle in self._vehicles.values():
            if vehicle.release_ns <= now:
                for kind, item, log_time in vehicle.held:
                    self._log(kind, item, log_time)
                vehicle.held.clear()
        self._announce(batch)

    def _vehicle(self, vehicle: str, now_ns: int) -> _Vehicle:
        """What is kept of `vehicle`; the first time, its channels are advertised (all of them,
        so clients can subscribe before its first payload) and its payloads start held."""
        if vehicle not in self._vehicles:
            self._vehicles[vehicle] = _Vehicle(release_ns=now_ns + self._grace_ns)
            for group in (*SIGNAL_GROUPS, EVENTS):
                name = topic(vehicle, group)
                self._channels[name] = Channel(
                    name,
                    schema=self._schemas[group],
                    message_encoding=MESSAGE_ENCODING,
                    context=self._context,
                    metadata={"vehicle": vehicle},
                )
        return self._vehicles[vehicle]

    def _log(self, kind: str, item: dict[str, Any], log_time: int) -> None:
        """A sample on its groups' channels, or an event on its channel (and kept for replay)."""
        vehicle = item["vehicle"]
        if kind == EVENTS:
            self._keep(item)
            self._channels[topic(vehicle, EVENTS)].log(item, log_time=log_time)
            return
        for group, names in SIGNAL_GROUPS.items():
            message = {name: item.get(name) for name in names}
            self._channels[topic(vehicle, group)].log(message, log_time=log_time)
        self.forwarded += 1

    def _keep(self, event: dict[str, Any]) -> None:
        """Add `event` to its vehicle's current run (a seq going back starts a new run)."""
        run = self._vehicles[event["vehicle"]].events
        if run and event["seq"] <= run[-1]["seq"]:
            run.clear()
        run.append(event)
        del run[: -self._replay_events]

    def _status(self, vehicle: str, key: str, message: str, level: StatusLevel) -> None:
        """Publish a status message about `vehicle` and keep it for clients yet to come."""
        status_id = f"{vehicle}/{key}"
        self._vehicles[vehicle].statuses[status_id] = (message, level)
        self.server.publish_status(message, level, id=status_id)

    def _announce(self, batch: Batch) -> None:
        """Status messages for vehicles whose liveliness appeared or disappeared, and for losses."""
        for vehicle in sorted(batch.alive - self._alive):
            self._status(vehicle, "alive", f"{vehicle} online", StatusLevel.Info)
        for vehicle in sorted(self._alive - batch.alive):
            self._status(vehicle, "alive", f"{vehicle} offline", StatusLevel.Warning)
        self._alive = batch.alive
        for vehicle, stream, count in batch.misses:
            if vehicle not in self._vehicles:  # a loss zenoh-ext could not attribute
                continue
            what = "samples" if stream == "telemetry" else "events"
            self._status(
                vehicle, f"lost/{stream}", f"{vehicle}: {count} {what} lost in transit", StatusLevel.Warning
            )

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        """Note a subscription for `forward` to answer: the SDK calls this from its own thread,
        which must not wait for, nor call back into, the SDK."""
        self._subscribed.append((client.id, channel.topic))  # deque appends are atomic

    def _welcome(self) -> None:
        """A client's first subscription brings it the statuses; one to a vehicle's events channel
        brings it the events of the vehicle's current run."""
        while self._subscribed:
            client_id, name = self._subscribed.popleft()
            if client_id not in self._clients:
                self._clients.add(client_id)
                for vehicle in self._vehicles.values():
                    for status_id, (message, level) in vehicle.statuses.items():
                        self.server.publish_status(message, level, id=status_id)
            vehicle_id, _, group = name.strip("/").partition("/")
            if group == EVENTS and vehicle_id in self._vehicles:
                for event in self._vehicles[vehicle_id].events:
                    self._channels[name].log(event)

    def close(self) -> None:
        """Stop the front and the server (clients are disconnected)."""
        if self.front is not None:
            self.front.close()
        self.server.stop()
