"""Real Zenoh sessions on loopback: samples, events, liveliness, queries, degraded start, close."""

from __future__ import annotations

import logging
import math
import threading
import time
from pathlib import Path

import pytest
import zenoh
from telemetry_helpers import PREFIX, VEHICLE, free_endpoint, full_sample, stuck_status_provider

from smlc_rover.telemetry import QueryFailed, Telemetry, TelemetrySubscriber
from smlc_rover.telemetry.schema import SAMPLE_FIELDS, SCHEMA_VERSION, encode
from smlc_rover.telemetry.zconfig import consumer_config, peer_config

N_SAMPLES = 50


def test_samples_carry_every_field_and_increasing_seq(telemetry, subscriber):
    sent = [full_sample(step) for step in range(N_SAMPLES)]
    assert all(telemetry.publish_sample(sample) for sample in sent)
    assert subscriber.wait_samples(N_SAMPLES, timeout=5.0), len(subscriber.samples())
    received = subscriber.samples()
    assert [r["seq"] for r in received] == list(range(N_SAMPLES))
    names = {f.name for f in SAMPLE_FIELDS}
    for got, want in zip(received, sent, strict=True):
        assert set(got) == names
        assert got["schema"] == SCHEMA_VERSION and got["vehicle"] == VEHICLE
        assert {k: got[k] for k in want} == want
    assert not subscriber.rejected
    # The worker counts a put once it returns, which may be after the sample arrived.
    assert subscriber.wait_until(lambda: telemetry.stats()["published"] == N_SAMPLES, timeout=5.0)


def test_non_finite_values_arrive_as_null(telemetry, subscriber):
    sample = {**full_sample(), "lead_position": math.nan, "gap": math.inf, "k": None}
    telemetry.publish_sample(sample)
    assert subscriber.wait_samples(1, timeout=5.0)
    got = subscriber.samples()[0]
    assert (got["lead_position"], got["gap"], got["k"]) == (None, None, None)
    assert got["ego_speed"] == sample["ego_speed"]


def test_subscriber_rejects_unknown_schema_with_the_reason(endpoint):
    foreign = zenoh.open(peer_config([endpoint]))  # a publisher of a future schema version
    sub = TelemetrySubscriber(consumer_config([endpoint]), "*", PREFIX)
    key = f"{PREFIX}/{VEHICLE}/v1/telemetry"
    # BLOCK: on a loaded machine the default (DROP) may lose one of the four, which this
    # test is not about
    publisher = foreign.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
    try:
        assert sub.wait_until(lambda: publisher.matching_status.matching, timeout=5.0)
        publisher.put(encode({**full_sample(), "schema": "v9", "seq": 0, "vehicle": VEHICLE}))
        publisher.put(b"{not json")
        publisher.put(encode({**full_sample(), "schema": "v1", "seq": 0, "vehicle": "other"}))
        publisher.put(
            encode({**full_sample(), "schema": "v1", "seq": 1, "vehicle": VEHICLE, "state": "x" * 70_000})
        )
        assert sub.wait_until(lambda: len(sub.rejected) == 4, timeout=5.0)
    finally:
        publisher.undeclare()
        sub.close()
        foreign.close()
    first, second, third, fourth = sub.rejected
    assert "unknown telemetry schema 'v9'" in first and key in first
    assert "payload is not JSON" in second
    assert "does not match the key" in third  # filed under its key, never under 'other'
    assert "bytes, over 65536: not read" in fourth  # never held for a reader

    assert sub.samples() == []


def test_events_are_published_with_their_own_seq(telemetry, subscriber):
    telemetry.publish_sample(full_sample())
    telemetry.publish_event(
        {
            "kind": "transition",
            "time": 1.5,
            "from_state": "ACTIVE",
            "to_state": "FAILSAFE",
            "reason": "state stale for 0.21 s",
        }
    )
    telemetry.publish_event({"kind": "log", "level": "warning", "message": "lead lost"})
    assert subscriber.wait_until(lambda: len(subscriber.events()) == 2, timeout=5.0)
    first, second = subscriber.events()
    assert (first["seq"], second["seq"]) == (0, 1)
    assert (first["to_state"], first["reason"], first["time"]) == ("FAILSAFE", "state stale for 0.21 s", 1.5)
    assert second["time"] is None and second["message"] == "lead lost"
    assert abs(second["wall_time"] - time.time()) < 60


def test_status_and_params_queryables_answer(telemetry, subscriber, provided):
    status = subscriber.query_status(VEHICLE)
    assert status["state"] == "ACTIVE" and status["counters"] == {"steps": 42}
    assert (status["schema"], status["vehicle"]) == (SCHEMA_VERSION, VEHICLE)
    assert set(status["telemetry"]) == {
        "published",
        "dropped",
        "failures",
        "queued",
        "samples",
        "events",
        "queries_dropped",
    }
    assert subscriber.query_params(VEHICLE) == {
        **provided["params"],
        "schema": SCHEMA_VERSION,
        "vehicle": VEHICLE,
    }
    provided["params"] = {"k": 2.0}
    assert subscriber.query_params(VEHICLE)["k"] == 2.0


def test_failing_provider_gives_an_error_reply(telemetry, subscriber, provided):
    provided["status"] = None  # dict(None) raises in the provider's answer
    with pytest.raises(QueryFailed, match="status provider failed"):
        subscriber.query_status(VEHICLE)
    assert telemetry.failures == 1
    assert subscriber.query_params(VEHICLE)["k"] == 1.25


def test_query_for_an_absent_vehicle_fails_clearly(telemetry, subscriber):
    with pytest.raises(QueryFailed, match="test/smlc/nobody/v1/status"):
        subscriber.query_status("nobody", timeout=0.3)


def test_liveliness_appears_on_start_and_disappears_on_close(endpoint):
    sub = TelemetrySubscriber(consumer_config([endpoint]), "*", PREFIX)
    try:
        assert sub.alive() == set()
        tel = Telemetry(PREFIX, VEHICLE, zenoh_config=peer_config([endpoint]))
        assert tel.start()
        assert sub.wait_alive(VEHICLE, timeout=5.0)
        tel.close()
        assert sub.wait_alive(VEHICLE, present=False, timeout=5.0)
        assert sub.liveliness_changes == [(VEHICLE, True), (VEHICLE, False)]
    finally:
        sub.close()


def test_wildcard_subscriber_tells_vehicles_apart(endpoint):
    other = free_endpoint()
    tel_a = Telemetry(PREFIX, "a", zenoh_config=peer_config([endpoint]))
    tel_b = Telemetry(PREFIX, "b", zenoh_config=peer_config([other]))
    assert tel_a.start() and tel_b.start()
    sub = TelemetrySubscriber(consumer_config([endpoint, other]), "*", PREFIX)
    try:
        assert sub.wait_until(lambda: sub.alive() == {"a", "b"}, timeout=5.0)
        assert sub.wait_until(lambda: tel_a.matched and tel_b.matched, timeout=5.0)
        tel_a.publish_sample(full_sample(1))
        tel_b.publish_sample(full_sample(2))
        assert sub.wait_samples(2, timeout=5.0)
        assert {(s["vehicle"], s["time"]) for s in sub.samples()} == {
            ("a", full_sample(1)["time"]),
            ("b", full_sample(2)["time"]),
        }
        assert sub.query_status("b")["vehicle"] == "b"
    finally:
        sub.close()
        tel_a.close()
        tel_b.close()


@pytest.mark.realtime
def test_publish_without_subscribers_never_waits(telemetry):
    assert not telemetry.matched
    sample = full_sample()
    start = time.perf_counter()
    queued = sum(telemetry.publish_sample(sample) for _ in range(2000))
    elapsed = time.perf_counter() - start
    assert queued + telemetry.dropped == 2000
    # Generous bound (50x the measured cost) only to catch a call that waits on the network.
    assert elapsed < 1.0, f"2000 publish_sample calls took {elapsed:.3f} s"
    assert telemetry.stats()["queued"] <= 256


def test_stalled_worker_drops_and_counts_instead_of_blocking(endpoint):
    entered, release, stuck_status = stuck_status_provider()
    tel = Telemetry(PREFIX, VEHICLE, zenoh_config=peer_config([endpoint]), status=stuck_status, queue_size=8)
    assert tel.start()
    sub = TelemetrySubscriber(consumer_config([endpoint]), VEHICLE, PREFIX)
    try:
        assert sub.wait_until(lambda: tel.matched, timeout=5.0)
        replies: list[dict] = []
        asker = threading.Thread(target=lambda: replies.append(sub.query_status(VEHICLE, 10.0)))
        asker.start()
        assert entered.wait(5.0), "the status query never reached the provider"
        results = [tel.publish_sample(full_sample(i)) for i in range(50)]
        assert results == [True] * 8 + [False] * 42
        assert tel.dropped == 42
        release.set()
        asker.join(10.0)
        assert replies and replies[0]["telemetry"]["dropped"] == 42
        # The reply goes out before the worker drains the queue: wait for the drain.
        assert sub.wait_until(lambda: tel.stats()["queued"] == 0, timeout=10.0)
        assert tel.publish_sample(full_sample(50))
        assert sub.wait_samples(9, timeout=10.0), [s["seq"] for s in sub.samples()]
        assert [s["seq"] for s in sub.samples()] == [*range(8), 50]
    finally:
        release.set()
        sub.close()
        tel.close()


def test_close_puts_every_sample_queued_before_it(endpoint):
    """close() flushes: every sample queued before it is put, even behind a slow query."""
    entered, release, stuck_status = stuck_status_provider()
    tel = Telemetry(PREFIX, VEHICLE, zenoh_config=peer_config([endpoint]), status=stuck_status)
    assert tel.start()
    sub = TelemetrySubscriber(consumer_config([endpoint]), VEHICLE, PREFIX)
    asker = threading.Thread(target=lambda: sub.query_status(VEHICLE, 10.0))
    try:
        asker.start()
        assert entered.wait(5.0), "the status query never reached the provider"
        assert all(tel.publish_sample(full_sample(i)) for i in range(20))  # behind the query
        release.set()
        tel.close()
        assert tel.stats()["published"] == 20 and tel.stats()["failures"] == 0
    finally:
        release.set()
        asker.join(10.0)
        sub.close()
        tel.close()


def test_bad_config_file_gives_a_noop_telemetry(tmp_path: Path, caplog):
    bad = tmp_path / "broken.json5"
    bad.write_text("{ mode: 'peer', listen: { endpoints: [ 42 ] ")
    tel = Telemetry(PREFIX, VEHICLE, zenoh_config=bad)
    with caplog.at_level(logging.WARNING, logger="smlc_rover.telemetry"):
        assert tel.start() is False
    assert tel.available is False
    assert "broken.json5" in tel.error and "invalid" in tel.error
    assert "telemetry is disabled" in caplog.text and "broken.json5" in caplog.text
    assert tel.publish_sample(full_sample()) is False
    assert tel.publish_event({"kind": "log", "level": "info", "message": "x"}) is False
    tel.close()


def test_missing_config_file_is_named(tmp_path: Path):
    tel = Telemetry(PREFIX, VEHICLE, zenoh_config=tmp_path / "nope.json5")
    assert not tel.start()
    assert "nope.json5" in tel.error and "does not exist" in tel.error


def test_port_in_use_gives_a_noop_telemetry(telemetry, endpoint, caplog):
    second = Telemetry(PREFIX, "other", zenoh_config=peer_config([endpoint]))
    with caplog.at_level(logging.WARNING, logger="smlc_rover.telemetry"):
        assert second.start() is False
    assert second.available is False and "Address already in use" in second.error
    assert "Address already in use" in caplog.text
    second.close()
    assert telemetry.available


@pytest.mark.realtime
def test_close_is_prompt_and_idempotent():
    tel = Telemetry(PREFIX, VEHICLE, zenoh_config=peer_config([free_endpoint()]))
    assert tel.start()
    for step in range(200):
        tel.publish_sample(full_sample(step))
    start = time.perf_counter()
    tel.close()
    tel.close()
    assert time.perf_counter() - start < 1.5
    assert tel.available is False and tel.publish_sample(full_sample()) is False


@pytest.mark.realtime
def test_close_is_bounded_even_with_a_stuck_provider(endpoint):
    entered, release = threading.Event(), threading.Event()

    def stuck_params() -> dict:
        entered.set()
        release.wait(10.0)
        return {}

    tel = Telemetry(
        PREFIX, VEHICLE, zenoh_config=peer_config([endpoint]), params=stuck_params, close_timeout=0.5
    )
    assert tel.start()
    sub = TelemetrySubscriber(consumer_config([endpoint]), VEHICLE, PREFIX)
    outcome: list[BaseException] = []

    def ask() -> None:
        try:
            sub.query_params(VEHICLE, timeout=1.0)
        except QueryFailed as exc:  # the replier went away mid-query
            outcome.append(exc)

    asker = threading.Thread(target=ask)
    try:
        asker.start()
        assert entered.wait(5.0)
        start = time.perf_counter()
        tel.close()
        assert time.perf_counter() - start < 1.0
    finally:
        release.set()
        asker.join(10.0)
        sub.close()
    assert len(outcome) == 1 and "no reply" in str(outcome[0])
