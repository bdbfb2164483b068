"""A telemetry consumer: decoded samples and events of one vehicle or all, liveliness, queries.

Zenoh callbacks here only file the payload under a lock (no Zenoh calls, no
waiting, no decoding: about 2 us a sample instead of 25, in a process whose other
threads may be a control loop); readers decode what was filed when they take
snapshots, drain or wait, in their own thread. Payloads with an unknown schema or a
bad field are never raised: they are kept, with the reason, in `rejected`.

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
    cut,
    decode_event,
    decode_reply,
    decode_sample,
    decode_truth,
    shown,
)
from smlc_rover.telemetry.zconfig import ConfigSource, consumer_config, load_config

_POLL_S = 0.05
MAX_PAYLOAD_BYTES = 65_536
"""Larger payloads are refused on arrival, never filed: a sample is about 400 bytes, and the
filed payloads wait for a reader (up to max_items of them per stream)."""

Decoder = Callable[[bytes], dict[str, Any]]
Filed = tuple[str, bytes | int]
"""A payload as it arrived, not yet decoded: (key expression, payload), or the payload's size
in its place when it is over MAX_PAYLOAD_BYTES (refused, in its turn, unread)."""
SAMPLES, EVENTS, TRUTH = "telemetry", "event", "truth"  # the streams, named as their key's last chunk


class _Stream:
    """One stream's payloads: filed by Zenoh's callback, decoded by the first reader."""

    __slots__ = ("decode", "filed", "items", "max_items")

    def __init__(self, decode: Decoder, max_items: int) -> None:
        self.decode = decode
        self.max_items = max_items
        """The bound of both deques (a deque's maxlen is typed optional)."""
        self.filed: deque[Filed] = deque(maxlen=max_items)
        self.items: deque[dict[str, Any]] = deque(maxlen=max_items)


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
        self._rejected: deque[str] = deque(maxlen=1000)
        self.liveliness_changes: list[tuple[str, bool]] = []
        self._cond = threading.Condition()  # an RLock: `rejected` may be read under it
        self._streams = {
            SAMPLES: _Stream(decode_sample, max_items),
            EVENTS: _Stream(decode_event, max_items),
            TRUTH: _Stream(decode_truth, max_items),
        }
        self._alive: set[str] = set()
        self._sources: dict[str, tuple[str, str]] = {}  # publisher id -> (vehicle, stream)
        self._new_misses: deque[tuple[str, str, int]] = deque(maxlen=1000)  # until taken
        self.misses: dict[tuple[str, str], int] = {}
        self._session = zenoh.open(load_config(zenoh_config, consumer_config()))
        self._subscribers: list[Any] = []
        self._backfill = Backfill(self._session, self._cond, self._release)
        try:
            for stream, key, count in (
                (SAMPLES, self.keys.telemetry, self.history.samples),
                (EVENTS, self.keys.event, self.history.events),
            ):
                self._subscribers += declare_subscriber(
                    self._session,
                    key,
                    count,
                    self.history.recovery,
                    self._collector(stream, backfill=count > 0),
                    self._on_miss,
                )
            if truth:
                self._subscribers.append(
                    self._session.declare_subscriber(self.keys.truth, self._collector(TRUTH, backfill=False))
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

    def _collector(self, stream: str, backfill: bool) -> Callable[[zenoh.Sample], None]:
        """A subscriber callback that files payloads for `stream` (with `backfill`, through
        the backfill, which may hold a new publisher's samples until the start of its run is
        fetched); it files the sender under its vehicle and `stream`, so its misses can be
        named."""
        store = self._streams[stream]

        def on_sample(sample: zenoh.Sample) -> None:
            item = _filed(sample)
            source = source_of(sample)
            with self._cond:
                if source is not None:
                    self._sources[source] = (self._vehicle_of(item[0]), stream)
                if not backfill or self._backfill.admit(sample, stream, item, _filed):
                    self._file(store, [item])
                    self._cond.notify_all()

        return on_sample

    def _vehicle_of(self, key: str) -> str:
        """The vehicle a key names ("?" for a key outside the prefix: its payload is rejected
        when decoded)."""
        try:
            return vehicle_of(self.keys.prefix, key)
        except KeyExprError:
            return "?"

    def _file(self, stream: _Stream, items: list[Filed]) -> None:
        """File `items` for the readers (lock held). Were the filed payloads to overflow, they
        are decoded first: a late reader loses the oldest decoded items, as it always did,
        and junk never pushes out a payload that was not yet read."""
        if len(stream.filed) + len(items) > stream.max_items:
            self._decoded(stream)
        stream.filed.extend(items)

    def _decoded(self, stream: _Stream) -> deque[dict[str, Any]]:
        """The stream's items, once what was filed is decoded (call with the lock held)."""
        filed, items = stream.filed, stream.items
        while filed:
            item = self._decode(*filed.popleft(), stream.decode)
            if item is not None:
                items.append(item)
        return items

    def _decode(self, key: str, payload: bytes | int, decode: Decoder) -> dict[str, Any] | None:
        """The payload's item, or None after recording why it was rejected."""
        if isinstance(payload, int):
            self._rejected.append(
                f"{cut(key)}: payload of {payload} bytes, over {MAX_PAYLOAD_BYTES}: not read"
            )
            return None
        try:
            item = decode(payload)
            if item.get("vehicle") != vehicle_of(self.keys.prefix, key):
                raise SchemaError(f"vehicle {shown(item.get('vehicle'))} does not match the key")
        except (SchemaError, KeyExprError) as exc:
            self._rejected.append(f"{cut(key)}: {exc}")
            return None
        return item

    @property
    def rejected(self) -> deque[str]:
        """Why payloads were refused, oldest first (what has arrived is decoded first); a
        reader may pop from it."""
        with self._cond:
            for stream in self._streams.values():
                self._decoded(stream)
            return self._rejected

    def _release(self, stream: str, items: list[Filed]) -> None:
        """Deliver a new publisher's fetched start and held samples (the lock is held)."""
        self._file(self._streams[stream], items)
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

    def _snapshot(self, stream: str, clear: bool) -> list[dict[str, Any]]:
        """The items of `stream`, oldest first, optionally removing them."""
        with self._cond:
            store = self._decoded(self._streams[stream])
            items = list(store)
            if clear:
                store.clear()
            return items

    def samples(self) -> list[dict[str, Any]]:
        """A snapshot of the samples received so far (oldest first)."""
        return self._snapshot(SAMPLES, clear=False)

    def events(self) -> list[dict[str, Any]]:
        """A snapshot of the events received so far (oldest first)."""
        return self._snapshot(EVENTS, clear=False)

    def take_samples(self) -> list[dict[str, Any]]:
        """The samples received since the last take, removing them (for streaming consumers)."""
        return self._snapshot(SAMPLES, clear=True)

    def take_events(self) -> list[dict[str, Any]]:
        """The events received since the last take, removing them."""
        return self._snapshot(EVENTS, clear=True)

    def take_truth(self) -> list[dict[str, Any]]:
        """The truth records received since the last take, removing them (empty without `truth`)."""
        return self._snapshot(TRUTH, clear=True)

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
        return self.wait_until(lambda: len(self._decoded(self._streams[SAMPLES])) >= count, timeout)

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


def _filed(sample: zenoh.Sample) -> Filed:
    """A sample as filed for decoding later: its key and payload (its size, if too large)."""
    payload = sample.payload
    size = len(payload)
    return (str(sample.key_expr), size if size > MAX_PAYLOAD_BYTES else payload.to_bytes())
