"""The backfill on real Zenoh sessions: a publisher's first samples come from its cache.

The race it repairs (a new publisher's live samples delivered before zenoh-ext's history
query for it returns) cannot be forced between sessions, so these tests hand the backfill
the samples that race produces: a publisher that sent samples 0..9 before a subscriber
existed, whose sample 10 is the first one a plain subscriber sees.
"""

from __future__ import annotations

import queue
import threading

import pytest
import zenoh
from telemetry_helpers import free_endpoint

from smlc_rover.telemetry.advanced import declare_publisher
from smlc_rover.telemetry.backfill import Backfill
from smlc_rover.telemetry.history import PublisherHistory
from smlc_rover.telemetry.zconfig import consumer_config, peer_config

KEY = "smlc/test/backfill/telemetry"
EARLY = 10  # samples sent before anyone listened


def number(sample: zenoh.Sample) -> int:
    return int(sample.payload.to_string())


def wait_matched(session: zenoh.Session, key: str) -> None:
    """Return once a subscriber on `key` is known to `session` (a plain publisher's probe)."""
    probe = session.declare_publisher(key)
    matched = threading.Event()
    listener = probe.declare_matching_listener(lambda status: matched.set() if status.matching else None)
    try:
        assert matched.wait(10) or probe.matching_status.matching, f"no subscriber on {key}"
    finally:
        listener.undeclare()
        probe.undeclare()


class Released:
    """The backfill's output: (stream, items) per release, waited on with a timeout."""

    def __init__(self) -> None:
        self.lock = threading.Condition()
        self.batches: queue.SimpleQueue[tuple[str, list[int]]] = queue.SimpleQueue()

    def __call__(self, stream: str, items: list[int]) -> None:
        self.batches.put((stream, items))

    def next(self) -> tuple[str, list[int]]:
        return self.batches.get(timeout=10)


@pytest.fixture
def rig():
    """A publisher that sent 0..9 to nobody (before the subscriber's session existed: a peer
    may be sent data before its interests are known), a subscriber session with a plain
    subscriber receiving from then on, and a backfill on that session."""
    endpoint = free_endpoint()
    with zenoh.open(peer_config(listen=(endpoint,))) as pub_session:
        publisher = declare_publisher(pub_session, KEY, 50, PublisherHistory(), zenoh.Priority.DATA)
        for n in range(EARLY):
            publisher.put(str(n))
        with zenoh.open(consumer_config((endpoint,))) as sub_session:
            live: queue.SimpleQueue[zenoh.Sample] = queue.SimpleQueue()
            subscriber = sub_session.declare_subscriber(KEY, live.put)
            wait_matched(pub_session, KEY)
            released = Released()
            backfill = Backfill(sub_session, released.lock, released)
            try:
                yield publisher, live, backfill, released
            finally:
                backfill.close()
                subscriber.undeclare()
                publisher.undeclare()


def test_a_publisher_first_seen_past_its_start_is_filled_in_from_its_cache_in_order(rig):
    publisher, live, backfill, released = rig
    publisher.put(str(EARLY))
    publisher.put(str(EARLY + 1))
    first, second = live.get(timeout=10), live.get(timeout=10)
    assert first.source_info.source_sn == EARLY
    with released.lock:  # both arrive before the fetch can release: both are held
        assert not backfill.admit(first, "telemetry", number(first), number)
        assert not backfill.admit(second, "telemetry", number(second), number)
    assert released.next() == ("telemetry", list(range(EARLY + 2)))
    publisher.put(str(EARLY + 2))
    third = live.get(timeout=10)
    with released.lock:
        assert backfill.admit(third, "telemetry", number(third), number)  # delivered at once


def test_a_publisher_first_seen_at_its_start_passes_straight_through():
    endpoint = free_endpoint()
    with (
        zenoh.open(peer_config(listen=(endpoint,))) as pub_session,
        zenoh.open(consumer_config((endpoint,))) as sub_session,
    ):
        live: queue.SimpleQueue[zenoh.Sample] = queue.SimpleQueue()
        subscriber = sub_session.declare_subscriber(KEY, live.put)
        publisher = declare_publisher(pub_session, KEY, 50, PublisherHistory(), zenoh.Priority.DATA)
        plain = pub_session.declare_publisher(KEY)
        wait_matched(pub_session, KEY)
        released = Released()
        backfill = Backfill(sub_session, released.lock, released)
        try:
            publisher.put("0")
            plain.put("7")
            for sample in (live.get(timeout=10), live.get(timeout=10)):
                with released.lock:
                    assert backfill.admit(sample, "telemetry", number(sample), number)
            assert released.batches.empty()
        finally:
            backfill.close()
            for declared in (subscriber, publisher, plain):
                declared.undeclare()
