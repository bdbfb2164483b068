"""A telemetry consumer: decoded samples and events of one vehicle or all, liveliness, queries.

Zenoh callbacks here only decode and append under a lock (no Zenoh calls, no
waiting); readers take snapshots or drain. Payloads with an unknown schema or a
bad field are not raised in Zenoh's thread: they are kept, with the reason, in
`rejected`.

Samples and events are subscribed with zenoh-ext's advanced subscriber
(advanced.py): on joining, and whenever a new run of a service appears, it gets
the publisher's cached samples and events; samples missed in transit are fetched
from the cache while it holds them, and those lost for good are counted by vehicle
and stream (`misses`, `take_misses`). A publisher that appears after the
subscriber (a restart) has the start of its run fetched from its cache by the
backfill (backfill.py), which zenoh-ext alone can lose.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import zenoh
import zenoh.ext as zext

from smlc_rover.telemetry.advanced import declare_subscriber, source_of
from smlc_rover.telemetry.backfill import Backfill
from smlc_rover.telemetry.history import SubscriberHistory
from smlc_rover.telemetry.keys import (
    DEFAULT_PREFIX,
    WILDCARD_VEHICLE,
    KeyExprError,
    subscription_keys,
    vehicle_keys,
    vehicle_of,
)
from smlc_rover.telemetry.schema import (
    SchemaError,
    decode_event,
    decode_reply,
    decode_sample,
    decode_truth,
)
from smlc_rover.telemetry.zconfig import ConfigSource, consumer_config, load_config

_POLL_S = 0.05

Decoder = Callable[[bytes], dict[str, Any]]
SAMPLES, EVENTS, TRUTH = "telemetry", "event", "truth"  # the streams, named as their key's last chunk


class QueryFailed(RuntimeError):
    """A status or params query got no usable reply; the message names the key and why."""


class TelemetrySubscriber:
    """Collects one vehicle's (or every vehicle's, with `*`) telemetry and tracks liveliness."""

    def __init__(
        self,
        zenoh_config: ConfigSource = None,
        vehicle: str = WILDCARD_VEHICLE,
        prefix: str = DEFAULT_PREFIX,
        *,
        max_items: int = 100_000,
        history: SubscriberHistory | None = None,
        truth: bool = False,
    ) -> None:
        """Open a session (default: a peer connecting to the service on loopback) and subscribe;
        with `truth`, to the simulator's truth records too (a plain subscription: no cache)."""
        self.keys = subscription_keys(prefix, vehicle)
        self.history = history or SubscriberHistory()
        self.rejected: deque[str] = deque(maxlen=1000)
        self.liveliness_changes: list[tuple[str, bool]] = []
        self._cond = threading.Condition()
        self._samples: deque[dict[str, Any]] = deque(maxlen=max_items)
        self._events: deque[dict[str, Any]] = deque(maxlen=max_items)
        self._truth: deque[dict[str, Any]] = deque(maxlen=max_items)
        self._alive: set[str] = set()
        self._sources: dict[str, tuple[str, str]] = {}  # publisher id -> (vehicle, stream)
        self._new_misses: deque[tuple[str, str, int]] = deque(maxlen=1000)  # until taken
        self.misses: dict[tuple[str, str], int] = {}
        self._session = zenoh.open(load_config(zenoh_config, consumer_config()))
        self._subscribers: list[Any] = []
        self._backfill = Backfill(self._session, self._cond, self._release)
        try:
            for stream, key, store, decode, count in (
                (SAMPLES, self.keys.telemetry, self._samples, decode_sample, self.history.samples),
                (EVENTS, self.keys.event, self._events, decode_event, self.history.events),
            ):
                self._subscribers += declare_subscriber(
                    self._session,
                    key,
                    count,
                    self.history.recovery,
                    self._collector(stream, store, decode, backfill=count > 0),
                    self._on_miss,
                )
            if truth:
                self._subscribers.append(
                    self._session.declare_subscriber(
                        self.keys.truth, self._collector(TRUTH, self._truth, decode_truth, backfill=False)
                    )
                )
            self._subscribers.append(
                self._session.liveliness().declare_subscriber(
                    self.keys.alive, self._on_liveliness, history=True
                )
            )
        except Exception:
            self.close()
            raise

    def __enter__(self) -> TelemetrySubscriber:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def _collector(
        self, stream: str, store: deque[dict[str, Any]], decode: Decoder, backfill: bool
    ) -> Callable[[zenoh.Sample], None]:
        """A subscriber callback that decodes into `store` (with `backfill`, through the
        backfill, which may hold a new publisher's samples until the start of its run is
        fetched); it files the sender under its vehicle and `stream`, so its misses can be
        named."""

        def decoded(sample: zenoh.Sample) -> dict[str, Any] | None:
            return self._decode(sample, decode)

        def on_sample(sample: zenoh.Sample) -> None:
            item = decoded(sample)
            if item is None:
                return
            source = source_of(sample)
            with self._cond:
                if source is not None:
                    self._sources[source] = (item["vehicle"], stream)
                if not backfill or self._backfill.admit(sample, stream, item, decoded):
                    store.append(item)
                    self._cond.notify_all()

        return on_sample

    def _decode(self, sample: zenoh.Sample, decode: Decoder) -> dict[str, Any] | None:
        """The sample's item, or None after recording why it was rejected."""
        key = str(sample.key_expr)
        try:
            item = decode(sample.payload.to_bytes())
            if item.get("vehicle") != vehicle_of(self.keys.prefix, key):
                raise SchemaError(f"vehicle {item.get('vehicle')!r} does not match the key")
        except (SchemaError, KeyExprError) as exc:
            with self._cond:
                self.rejected.append(f"{key}: {exc}")
            return None
        return item

    def _release(self, stream: str, items: list[dict[str, Any]]) -> None:
        """Deliver a new publisher's fetched start and held samples (the lock is held)."""
        (self._samples if stream == SAMPLES else self._events).extend(items)
        self._cond.notify_all()

    def _on_miss(self, miss: zext.Miss) -> None:
        """Count payloads a publisher sent that are lost for good (not in its cache any more)."""
        with self._cond:
            vehicle, stream = self._sources.get(str(miss.source), ("?", "?"))
            self.misses[(vehicle, stream)] = self.misses.get((vehicle, stream), 0) + miss.nb
            self._new_misses.append((vehicle, stream, miss.nb))
            self._cond.notify_all()

    def take_misses(self) -> list[tuple[str, str, int]]:
        """The (vehicle, stream, count) losses reported since the last take, removing them."""
        with self._cond:
            taken = list(self._new_misses)
            self._new_misses.clear()
            return taken

    def missed(self, vehicle: str, stream: str = SAMPLES) -> int:
        """How many payloads of `vehicle`'s `stream` were lost for good, as zenoh-ext reported."""
        with self._cond:
            return self.misses.get((vehicle, stream), 0)

    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        """Track a vehicle's token appearing (PUT) or disappearing (DELETE)."""
        vehicle = vehicle_of(self.keys.prefix, str(sample.key_expr))
        present = sample.kind == zenoh.SampleKind.PUT
        with self._cond:
            if present:
                self._alive.add(vehicle)
            else:
                self._alive.discard(vehicle)
            self.liveliness_changes.append((vehicle, present))
            self._cond.notify_all()

    def _snapshot(self, store: deque[dict[str, Any]], clear: bool) -> list[dict[str, Any]]:
        """The items of `store`, oldest first, optionally removing them."""
        with self._cond:
            items = list(store)
            if clear:
                store.clear()
            return items

    def samples(self) -> list[dict[str, Any]]:
        """A snapshot of the samples received so far (oldest first)."""
        return self._snapshot(self._samples, clear=False)

    def events(self) -> list[dict[str, Any]]:
        """A snapshot of the events received so far (oldest first)."""
        return self._snapshot(self._events, clear=False)

    def take_samples(self) -> list[dict[str, Any]]:
        """The samples received since the last take, removing them (for streaming consumers)."""
        return self._snapshot(self._samples, clear=True)

    def take_events(self) -> list[dict[str, Any]]:
        """The events received since the last take, removing them."""
        return self._snapshot(self._events, clear=True)

    def take_truth(self) -> list[dict[str, Any]]:
        """The truth records received since the last take, removing them (empty without `truth`)."""
        return self._snapshot(self._truth, clear=True)

    def alive(self) -> set[str]:
        """Vehicles whose liveliness token is currently present."""
        with self._cond:
            return set(self._alive)

    def wait_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        """Wait up to `timeout` s for `condition()`; True if it held.

        It is evaluated under the lock on every arrival and at least every 50 ms, so it
        may also look at state outside this object.
        """
        deadline = time.monotonic() + timeout
        with self._cond:
            while not condition():
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                self._cond.wait(min(remaining, _POLL_S))
            return True

    def wait_samples(self, count: int, timeout: float) -> bool:
        """Wait until at least `count` samples are held."""
        return self.wait_until(lambda: len(self._samples) >= count, timeout)

    def wait_alive(self, vehicle: str, present: bool = True, timeout: float = 5.0) -> bool:
        """Wait until `vehicle`'s liveliness is `present` (or gone, with present=False)."""
        return self.wait_until(lambda: (vehicle in self._alive) == present, timeout)

    def query_status(self, vehicle: str, timeout: float = 2.0) -> dict[str, Any]:
        """The vehicle's status reply (state, counters, version, config summary, telemetry)."""
        return self._query(vehicle_keys(self.keys.prefix, vehicle).status, timeout)

    def query_params(self, vehicle: str, timeout: float = 2.0) -> dict[str, Any]:
        """The vehicle's learned controller parameters."""
        return self._query(vehicle_keys(self.keys.prefix, vehicle).params, timeout)

    def _query(self, key: str, timeout: float) -> dict[str, Any]:
        """The first valid reply to a get on `key`, or QueryFailed naming the key."""
        problems: list[str] = []
        for reply in self._session.get(key, timeout=timeout):
            if reply.ok is None:
                err = reply.err
                problems.append(err.payload.to_string() if err is not None else "empty reply")
                continue
            try:
                return decode_reply(reply.ok.payload.to_bytes())
            except SchemaError as exc:
                problems.append(str(exc))
        why = "; ".join(problems) or f"no reply within {timeout} s"
        raise QueryFailed(f"query {key}: {why}")

    def close(self) -> None:
        """Undeclare the subscribers, stop the backfill and close the session."""
        for subscriber in self._subscribers:
            subscriber.undeclare()
        self._subscribers = []
        self._backfill.close()
        self._session.close()
