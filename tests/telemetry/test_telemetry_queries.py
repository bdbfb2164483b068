"""Real Zenoh sessions on loopback: a flood of status and params queries from a hostile peer
can neither drop samples nor starve the worker (own queue, rate limit, cached reply bodies)."""

from __future__ import annotations

import logging
import threading
from collections.abc import Iterator, Mapping
from typing import Any

import pytest
import zenoh
from telemetry_helpers import PREFIX, VEHICLE, full_sample, started_telemetry, stuck_status_provider

from smlc_rover.service.config import TelemetryConfig
from smlc_rover.settings import ConfigError
from smlc_rover.telemetry import TelemetrySubscriber, vehicle_keys
from smlc_rover.telemetry.publisher import QUERY_QUEUE_SIZE
from smlc_rover.telemetry.ratelimit import TokenBucket
from smlc_rover.telemetry.zconfig import consumer_config

KEYS = vehicle_keys(PREFIX, VEHICLE)
TIMEOUT = 10.0  # of each get: only reached if a query is neither answered nor dropped


class DropLog(logging.Handler):
    """Sets `seen` at the first 'query dropped' warning of the telemetry and keeps them all."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.seen = threading.Event()
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        if "query dropped" in record.getMessage():
            self.messages.append(record.getMessage())
            self.seen.set()


@pytest.fixture
def drop_log() -> Iterator[DropLog]:
    handler = DropLog()
    logger = logging.getLogger("smlc_rover.telemetry")
    logger.addHandler(handler)
    yield handler
    logger.removeHandler(handler)


@pytest.fixture
def peer(endpoint: str) -> Iterator[zenoh.Session]:
    """A bare Zenoh peer connected to the service's endpoint, as a hostile querier would be."""
    session = zenoh.open(consumer_config([endpoint]))
    yield session
    session.close()


def reaches(session: zenoh.Session, key: str) -> bool:
    """Wait up to 5 s for a queryable on `key` to match a querier of `session`."""
    querier = session.declare_querier(key)
    matched = threading.Event()
    listener = querier.declare_matching_listener(lambda status: status.matching and matched.set())
    try:
        return querier.matching_status.matching or matched.wait(5.0)  # type: ignore[attr-defined]
    finally:
        listener.undeclare()
        querier.undeclare()


class Flood:
    """Gets sent at once without waiting, each recorded by Zenoh's callbacks: whether it was
    answered, and its end (a dropped query ends at once, unanswered)."""

    def __init__(self, session: zenoh.Session) -> None:
        """Wait until `session` reaches both queryables: a get sent before would end unanswered,
        as if dropped."""
        for key in (KEYS.status, KEYS.params):
            assert reaches(session, key), f"{key} never matched a queryable"
        self._session = session
        self._ended = threading.Semaphore(0)
        self._gets: list[tuple[list[zenoh.Reply], threading.Event]] = []

    def send(self, count: int, key: str = KEYS.status) -> None:
        """`count` more gets on `key`."""
        for _ in range(count):
            replies: list[zenoh.Reply] = []
            ended = threading.Event()

            def on_end(ended: threading.Event = ended) -> None:
                ended.set()
                self._ended.release()

            self._session.get(key, zenoh.handlers.Callback(replies.append, on_end), timeout=TIMEOUT)
            self._gets.append((replies, ended))

    def wait_ended(self, count: int) -> bool:
        """Wait until `count` more gets have ended (in any order)."""
        return all(self._ended.acquire(timeout=TIMEOUT) for _ in range(count))

    def outcomes(self) -> list[bool]:
        """Once every get has ended: whether each got a reply, in the order they were sent."""
        assert all(ended.wait(2 * TIMEOUT) for _, ended in self._gets)
        return [any(reply.ok is not None for reply in replies) for replies, _ in self._gets]


def test_a_query_flood_never_drops_a_sample_or_an_event(endpoint, peer, drop_log):
    """Queries used to take the sample queue's slots: with the worker busy, a flood filled it
    and the next samples were dropped ('telemetry queue is full')."""
    entered, release, stuck_status = stuck_status_provider()
    tel = started_telemetry(endpoint, status=stuck_status, queue_size=8)
    sub = TelemetrySubscriber(consumer_config([endpoint]), VEHICLE, PREFIX)
    try:
        assert sub.wait_until(lambda: tel.matched, timeout=5.0)
        gets = Flood(peer)
        gets.send(1)
        assert entered.wait(5.0), "the status query never reached the provider"
        gets.send(QUERY_QUEUE_SIZE + 8)  # more than the worker's queues can hold
        assert drop_log.seen.wait(5.0), "no query was dropped"
        assert all(tel.publish_sample(full_sample(i)) for i in range(7))
        assert tel.publish_event({"kind": "log", "level": "info", "message": "after the flood"})
        release.set()
        outcomes = gets.outcomes()
        assert sub.wait_samples(7, timeout=10.0) and sub.wait_until(lambda: sub.events(), timeout=10.0)
        assert [s["seq"] for s in sub.samples()] == list(range(7))
        assert tel.dropped == 0
        assert tel.stats()["queries_dropped"] == outcomes.count(False) > 0
    finally:
        release.set()
        sub.close()
        tel.close()


class CountingMapping(Mapping[str, Any]):
    """A provider's mapping that counts how often it is read in full (copied or encoded)."""

    def __init__(self, data: dict[str, Any]) -> None:
        self._data = data
        self.reads = 0

    def __getitem__(self, key: str) -> Any:
        return self._data[key]

    def __iter__(self) -> Iterator[str]:
        self.reads += 1
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)


def test_a_reply_body_is_encoded_once_per_provided_object(endpoint):
    """The worker rebuilt and re-encoded the reply for every query, so a flood cost a core."""
    provided = {"status": CountingMapping({"state": "ACTIVE"}), "params": CountingMapping({"k": 1.0})}
    tel = started_telemetry(
        endpoint,
        status=lambda: provided["status"],
        params=lambda: provided["params"],
        max_queries_per_s=1000.0,  # this test's queries all within the burst
    )
    sub = TelemetrySubscriber(consumer_config([endpoint]), VEHICLE, PREFIX)
    try:
        assert sub.wait_alive(VEHICLE) and sub.wait_until(lambda: tel.matched, timeout=5.0)
        first = [sub.query_status(VEHICLE) for _ in range(3)]
        assert [sub.query_params(VEHICLE)["k"] for _ in range(3)] == [1.0] * 3
        assert (provided["status"].reads, provided["params"].reads) == (1, 1)
        assert all(status["state"] == "ACTIVE" for status in first)

        assert tel.publish_sample(full_sample())
        assert sub.wait_samples(1, timeout=5.0)
        # The same object: its body is not encoded again, but the stats are fresh.
        assert sub.query_status(VEHICLE)["telemetry"]["samples"] == 1
        assert provided["status"].reads == 1

        old = provided["status"]
        provided["status"] = CountingMapping({"state": "FAILSAFE"})
        assert sub.query_status(VEHICLE)["state"] == "FAILSAFE"
        assert sub.query_status(VEHICLE)["state"] == "FAILSAFE"
        assert (old.reads, provided["status"].reads) == (1, 1)
    finally:
        sub.close()
        tel.close()


def test_queries_over_the_rate_are_dropped_unanswered_counted_and_logged_once(endpoint, peer, drop_log):
    """No query was ever refused: 1300-2500 queries/s from one peer took a quarter to half a core."""
    # One token and a refill of one per 1000 s: exactly the first query is answered.
    tel = started_telemetry(endpoint, max_queries_per_s=0.001)
    other = zenoh.open(consumer_config([endpoint]))  # the limit holds over all peers
    try:
        first, ours, theirs = Flood(peer), Flood(peer), Flood(other)
        first.send(1)
        assert first.outcomes() == [True]
        ours.send(10)
        theirs.send(10)
        theirs.send(10, KEYS.params)
        assert ours.outcomes() + theirs.outcomes() == [False] * 30
        assert tel.stats()["queries_dropped"] == 30
        assert drop_log.messages == [
            "status query dropped: over 0.001 queries/s (later drops are only counted)"
        ]
    finally:
        other.close()
        tel.close()


def test_a_stalled_worker_holds_a_bounded_number_of_queries(endpoint, peer):
    """Queries waiting for a busy worker are bounded on their own; the rest are dropped."""
    entered, release, stuck_status = stuck_status_provider()
    tel = started_telemetry(endpoint, status=stuck_status, max_queries_per_s=1e6)
    try:
        gets = Flood(peer)
        gets.send(1)
        assert entered.wait(5.0), "the status query never reached the provider"
        gets.send(QUERY_QUEUE_SIZE + 10)
        assert gets.wait_ended(10), "no query was dropped"  # the held ones wait for the worker
        assert tel.stats()["queries_dropped"] == 10
        release.set()
        assert sorted(gets.outcomes()) == [False] * 10 + [True] * (QUERY_QUEUE_SIZE + 1)
        assert tel.stats()["queries_dropped"] == 10
    finally:
        release.set()
        tel.close()


class FakeClock:
    """A monotonic clock the test advances by hand."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_token_bucket_allows_its_burst_then_its_rate():
    clock = FakeClock()
    bucket = TokenBucket(rate=50.0, burst=5.0, clock=clock)
    assert [bucket.take() for _ in range(6)] == [True] * 5 + [False]
    clock.now += 0.03  # one and a half tokens' worth
    assert [bucket.take(), bucket.take()] == [True, False]
    clock.now += 3600.0  # a long silence refills the burst, never more
    assert sum(bucket.take() for _ in range(10)) == 5
    for rate, burst in ((0.0, 1.0), (float("inf"), 1.0), (1.0, 0.5), (float("nan"), 1.0)):
        with pytest.raises(ValueError, match="token bucket"):
            TokenBucket(rate, burst)


def test_max_queries_per_s_is_validated():
    assert TelemetryConfig().max_queries_per_s == 50.0
    for bad in (0.0, 20_000.0, float("nan")):
        with pytest.raises(ConfigError, match="max_queries_per_s"):
            TelemetryConfig(max_queries_per_s=bad)
