"""The service's Zenoh edge: samples and events out, liveliness, status and params queryables.

The control loop only ever touches a bounded deque: `publish_sample` stamps the
sample and appends it (dropping, and counting, when full). A worker thread wakes
every `poll_interval` (5 ms; the service's 20 ms), drains the deque and owns every data-plane Zenoh
call: it encodes and puts samples and events, and answers queries. Polling,
rather than a blocking queue, spares the loop a thread wake-up (a syscall) per
sample. Queryable callbacks only append the query to a queue of its own (so a
query flood never takes a sample's place), and only while a token bucket allows
(`max_queries_per_s`, over all peers): the others are dropped unanswered and
counted. They never block Zenoh's threads, and the provider callables run on the
worker, one at a time; each reply body is encoded once per object a provider
returns, not per query. If Zenoh cannot start, the object logs why and stays a
no-op with `available = False`.

Samples and events go out through zenoh-ext's advanced publishers (advanced.py):
a late joiner gets the recent samples and the run's events from their caches, and a
subscriber that misses payloads is told how many. zenoh-ext's publisher has no
matching status, so a plain publisher on each key that never puts (a probe) tells
whether anyone listens.
"""

from __future__ import annotations

import itertools
import logging
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import Any

import zenoh
import zenoh.ext as zext

from smlc_rover.telemetry.advanced import declare_publisher
from smlc_rover.telemetry.history import PublisherHistory
from smlc_rover.telemetry.keys import DEFAULT_PREFIX, vehicle_keys
from smlc_rover.telemetry.ratelimit import TokenBucket
from smlc_rover.telemetry.schema import SCHEMA_VERSION, encode
from smlc_rover.telemetry.zconfig import ConfigSource, load_config, peer_config

log = logging.getLogger(__name__)

Provider = Callable[[], Mapping[str, Any]]

_SAMPLE, _EVENT, _STATUS, _PARAMS = "sample", "event", "status", "params"
_NOTHING: Mapping[str, Any] = MappingProxyType({})  # what an absent provider provides

QUERY_QUEUE_SIZE = 64  # queries waiting for the worker; more are dropped like those over the rate
QUERY_BURST_S = 0.1  # the query bucket holds this long's worth of queries (at least one)


class Telemetry:
    """Publishes one vehicle's telemetry over Zenoh without ever blocking the caller."""

    def __init__(
        self,
        prefix: str = DEFAULT_PREFIX,
        vehicle: str = "rover1",
        *,
        zenoh_config: ConfigSource = None,
        status: Provider | None = None,
        params: Provider | None = None,
        queue_size: int = 256,
        poll_interval: float = 0.005,
        close_timeout: float = 1.0,
        history: PublisherHistory | None = None,
        max_queries_per_s: float = 50.0,
    ) -> None:
        """Validate the keys (KeyExprError names a bad prefix or id); open nothing yet. `history`
        says what the caches keep for late joiners (default PublisherHistory()). At most
        `max_queries_per_s` status and params queries are answered per second, over all peers,
        in bursts of up to QUERY_BURST_S's worth. A provider must return a new mapping when
        its content changes: the encoded reply is cached on the returned object's identity."""
        if queue_size < 1:
            raise ValueError(f"telemetry queue_size must be >= 1, got {queue_size}")
        self.keys = vehicle_keys(prefix, vehicle)
        self.available = False
        self.error: str | None = None
        self.published = 0
        self.dropped = 0
        self.failures = 0
        self.queries_dropped = 0
        self.matched = False
        self._config_source = zenoh_config
        self.history = history or PublisherHistory()
        self._providers: dict[str, Provider] = {
            _STATUS: status or (lambda: _NOTHING),
            _PARAMS: params or (lambda: _NOTHING),
        }
        self._encoded: dict[str, tuple[Mapping[str, Any], bytes]] = {}  # kind: (provided, body)
        self._close_timeout = close_timeout
        self._pending: deque[tuple[str, Any]] = deque()
        self._capacity = queue_size
        self._queries: deque[tuple[str, zenoh.Query]] = deque()
        self.query_limit = TokenBucket(max_queries_per_s, max(1.0, max_queries_per_s * QUERY_BURST_S))
        """The status and params queries answered: at most `rate` a second, `burst` at once."""
        self._query_lock = threading.Lock()  # Zenoh may run queryable callbacks concurrently
        self._poll_interval = poll_interval
        self._stop = threading.Event()
        self._seq = {_SAMPLE: itertools.count(), _EVENT: itertools.count()}
        self._stamped = {_SAMPLE: 0, _EVENT: 0}  # payloads stamped per stream (the next seq)
        self._warned: set[str] = set()
        self._session: zenoh.Session | None = None
        self._publishers: dict[str, zext.AdvancedPublisher] = {}
        self._probes: dict[str, zenoh.Publisher] = {}
        self._declared: list[Any] = []
        self._worker: threading.Thread | None = None
        self._closed = False

    def __enter__(self) -> Telemetry:
        self.start()
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def start(self) -> bool:
        """Open the session and declare everything; on any failure log it and stay a no-op."""
        if self._session is not None or self._closed:
            return self.available
        try:
            self._session = zenoh.open(load_config(self._config_source, peer_config()))
            self._declare(self._session)
        except Exception as exc:  # any cause (file, port in use, ...) must not stop the service
            self.error = f"{type(exc).__name__}: {exc}"
            log.warning("Zenoh telemetry is disabled (the vehicle is still controlled): %s", self.error)
            self._close_zenoh()
            return False
        self._worker = threading.Thread(target=self._run, name=f"telemetry-{self.keys.vehicle}", daemon=True)
        self._worker.start()
        self.available = True
        log.info("Zenoh telemetry on %s/*", self.keys.base)
        return True

    def _declare(self, session: zenoh.Session) -> None:
        """Advanced publishers (DROP, so no put ever waits) with their probes, the liveliness
        token and both queryables."""
        keep = self._declared.append  # as we go, so a failure half-way still undeclares the rest
        h = self.history
        for kind, key, cache, priority in (
            (_SAMPLE, self.keys.telemetry, h.sample_cache, zenoh.Priority.DATA),
            (_EVENT, self.keys.event, h.event_cache, zenoh.Priority.DATA_HIGH),
        ):
            self._publishers[kind] = declare_publisher(session, key, cache, h, priority)
            keep(self._publishers[kind])
            self._probes[kind] = session.declare_publisher(key)
            keep(self._probes[kind])
        samples = self._probes[_SAMPLE]
        keep(samples.declare_matching_listener(self._on_matching))
        self.matched = self.matched or samples.matching_status.matching  # type: ignore[attr-defined]
        keep(session.liveliness().declare_token(self.keys.alive))
        for kind, key in ((_STATUS, self.keys.status), (_PARAMS, self.keys.params)):
            keep(session.declare_queryable(key, self._enqueuer(kind), complete=True))

    def subscribed(self) -> bool:
        """Whether subscribers match both the sample and the event key now (a rig waits on it)."""
        probes = dict(self._probes)
        # zenoh's stub types matching_status as bool; it is a MatchingStatus.
        return bool(probes) and all(
            p.matching_status.matching  # type: ignore[attr-defined]
            for p in probes.values()
        )

    def _on_matching(self, status: zenoh.MatchingStatus) -> None:
        """Track whether any subscriber matches the sample key (`matched`; the loop may read it)."""
        self.matched = status.matching

    def _enqueuer(self, kind: str) -> Callable[[zenoh.Query], None]:
        """A queryable callback that hands the query to the worker and returns at once."""

        def on_query(query: zenoh.Query) -> None:
            refused = self._admit(kind, query)
            if refused is not None:
                query.drop()  # finalised unanswered: the querier gets no reply
                self._warn_once("query", f"{kind} query dropped: {refused} (later drops are only counted)")

        return on_query

    def _admit(self, kind: str, query: zenoh.Query) -> str | None:
        """Queue `query` for the worker if the rate limit and the query queue allow it;
        otherwise count the drop and say why."""
        with self._query_lock:
            if len(self._queries) >= QUERY_QUEUE_SIZE:
                refused = "the query queue is full"
            elif not self.query_limit.take():
                refused = f"over {self.query_limit.rate:g} queries/s"
            else:
                self._queries.append((kind, query))
                return None
            self.queries_dropped += 1
        return refused

    def _offer(self, item: tuple[str, Any]) -> bool:
        """Hand `item` to the worker without waiting (deque appends are atomic); False if full."""
        if len(self._pending) >= self._capacity:
            return False
        self._pending.append(item)
        return True

    def _publish(self, kind: str, data: Mapping[str, Any]) -> bool:
        """Stamp and queue one payload of stream `kind`; count a drop if the queue is full."""
        if not self.available:
            return False
        if self._offer((kind, self._stamp(kind, data))):
            return True
        self.dropped += 1
        return False

    def _stamp(self, kind: str, data: Mapping[str, Any]) -> dict[str, Any]:
        """`data` after the header; seq counts every call, so queue drops show as gaps."""
        seq = next(self._seq[kind])  # itertools.count is atomic under the GIL: any thread may call
        self._stamped[kind] = max(self._stamped[kind], seq + 1)
        return {"schema": SCHEMA_VERSION, "seq": seq, "vehicle": self.keys.vehicle, **data}

    def publish_sample(self, sample: Mapping[str, Any]) -> bool:
        """Queue one control-step sample (fields of SAMPLE_FIELDS); True if queued, never blocks."""
        return self._publish(_SAMPLE, sample)

    def publish_event(self, event: Mapping[str, Any]) -> bool:
        """Queue an event (`kind` plus the fields of EVENT_KIND_FIELDS[kind]); never blocks."""
        return self._publish(_EVENT, {"time": None, "wall_time": time.time(), **event})

    def stats(self) -> dict[str, int]:
        """Counters of this publisher: published, dropped (queue full), failures, samples and
        events queued now, the samples and events stamped (each stream's next seq), and the
        queries dropped unanswered (over the rate limit or the query queue full)."""
        return {
            "published": self.published,
            "dropped": self.dropped,
            "failures": self.failures,
            "queued": len(self._pending),
            "samples": self._stamped[_SAMPLE],
            "events": self._stamped[_EVENT],
            "queries_dropped": self.queries_dropped,
        }

    def _run(self) -> None:
        """Worker: drain both queues every poll_interval until stopped, then flush what is left."""
        while True:
            stopping = self._stop.wait(self._poll_interval)
            for queue in (self._pending, self._queries):  # samples and events first
                while queue:
                    self._handle(*queue.popleft())
            if stopping:
                return

    def _handle(self, kind: str, data: Any) -> None:
        """Put one payload or answer one query; every data-plane Zenoh call happens here."""
        try:
            if kind in (_SAMPLE, _EVENT):
                self._publishers[kind].put(encode(data))
                self.published += 1
            else:
                self._answer(kind, data)
        except Exception as exc:  # a Zenoh fault must not kill the worker
            self._failed(kind, exc)

    def _failed(self, kind: str, exc: Exception) -> None:
        """Count a failed put or reply; log the first one of each kind (100 Hz would flood)."""
        self.failures += 1
        self._warn_once(kind, f"telemetry {kind} failed (later failures are only counted): {exc!r}")

    def _answer(self, kind: str, query: zenoh.Query) -> None:
        """Reply to a status or params query with the provider's answer, then finalise it."""
        key = self.keys.status if kind == _STATUS else self.keys.params
        with query:
            try:
                body = self._encoded_body(kind)
            except Exception as exc:  # the provider is service code: report, do not die
                self._failed(kind, exc)
                query.reply_err(encode({"error": f"{kind} provider failed: {exc!r}"}))
                return
            if kind == _STATUS:  # the stats, fresh for each reply, as its last member
                body = body[:-1] + b',"telemetry":' + encode(self.stats()) + b"}"
            query.reply(key, body, encoding=zenoh.Encoding.APPLICATION_JSON)

    def _encoded_body(self, kind: str) -> bytes:
        """The provider's mapping plus the header as JSON, encoded only when the provider
        returns another object than last time (a flood of queries must not re-encode it)."""
        provided = self._providers[kind]()
        cached = self._encoded.get(kind)
        if cached is None or cached[0] is not provided:
            header = {"schema": SCHEMA_VERSION, "vehicle": self.keys.vehicle}
            cached = (provided, encode({**provided, **header}))
            self._encoded[kind] = cached  # holding `provided` keeps its identity from being reused
        return cached[1]

    def _warn_once(self, kind: str, message: str) -> None:
        """Log `message` only the first time something of `kind` goes wrong."""
        if kind not in self._warned:
            self._warned.add(kind)
            log.warning(message)

    def close(self) -> None:
        """Flush the queue, undeclare everything and close the session, within close_timeout."""
        if self._closed:
            return
        self._closed = True
        self.available = False
        self.matched = False
        deadline = time.monotonic() + self._close_timeout
        self._stop.set()
        if self._worker is not None:
            self._worker.join(self._close_timeout / 2)  # the other half is for the session
            if self._worker.is_alive():
                log.warning("telemetry worker is stuck; closing without flushing")
        closer = threading.Thread(target=self._close_zenoh, name="telemetry-close", daemon=True)
        closer.start()
        closer.join(max(0.0, deadline - time.monotonic()))
        if closer.is_alive():
            log.warning("Zenoh session did not close within %.1f s; leaving it to exit", self._close_timeout)

    def _close_zenoh(self) -> None:
        """Undeclare the token, queryables and publishers, then close the session (best effort)."""
        for entity in reversed(self._declared):
            try:
                entity.undeclare()
            except Exception as exc:
                log.debug("undeclare failed: %r", exc)
        self._declared = []
        self._publishers = {}
        self._probes = {}
        if self._session is not None:
            try:
                self._session.close()
            except Exception as exc:
                log.debug("Zenoh session close failed: %r", exc)
            self._session = None
