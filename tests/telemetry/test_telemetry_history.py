"""Late joiners, dropped links and restarts over real Zenoh sessions on loopback (zenoh-ext).

Time here is the vehicle's: a step is 0.01 s of simulated time, so "5 s after the
start" is 500 published steps, not a sleep, and every wait is on an event.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import zenoh
from link_cut import CuttableLink
from telemetry_helpers import PREFIX, VEHICLE, drive, start_run

from smlc_rover.telemetry import Telemetry, TelemetrySubscriber
from smlc_rover.telemetry.history import PublisherHistory, SubscriberHistory
from smlc_rover.telemetry.schema import decode_event, decode_sample
from smlc_rover.telemetry.zconfig import consumer_config


def seqs(items: list[dict]) -> list[int]:
    return [item["seq"] for item in items]


@pytest.fixture
def run(endpoint: str) -> Iterator[Telemetry]:
    tel = start_run(endpoint)
    yield tel
    tel.close()


def test_a_subscriber_joining_5_s_late_gets_the_start_up_events_and_the_cached_samples(endpoint, run):
    drive(run, 0, 600)  # 6 s of vehicle time before the dashboard starts
    cache = run.history.sample_cache
    late = TelemetrySubscriber(consumer_config([endpoint]), VEHICLE, PREFIX)
    try:
        assert late.wait_until(
            lambda: len(late.events()) == 3 and len(late.samples()) == cache, timeout=10.0
        ), (len(late.events()), len(late.samples()))
        assert [(e["seq"], e.get("to_state"), e.get("message")) for e in late.events()] == [
            (0, "WAITING", None),
            (1, "ACTIVE", None),
            (2, None, "lead acquired"),
        ]
        assert seqs(late.samples()) == list(range(600 - cache, 600))
        assert late.samples()[-1]["time"] == pytest.approx(5.99)  # the current state
        drive(run, 600, 10)  # and live from there, nothing missing in between
        assert late.wait_samples(cache + 10, timeout=10.0)
        assert seqs(late.samples()) == list(range(600 - cache, 610))
        assert late.misses == {} and not late.rejected
    finally:
        late.close()


def test_a_subscriber_whose_link_drops_reports_how_many_samples_it_missed(endpoint):
    history = PublisherHistory(sample_cache=20)
    tel = start_run(endpoint, history)
    link = CuttableLink(int(endpoint.rsplit(":", 1)[1]))
    sub = TelemetrySubscriber(consumer_config([link.endpoint]), VEHICLE, PREFIX)
    try:
        assert sub.wait_until(lambda: tel.matched and len(sub.events()) == 3, timeout=10.0)
        drive(tel, 0, 50)
        assert sub.wait_samples(50, timeout=10.0)
        link.cut()
        assert sub.wait_alive(VEHICLE, present=False, timeout=10.0)
        assert sub.wait_until(lambda: not tel.matched, timeout=10.0)
        drive(tel, 50, 100)  # 1 s of vehicle time with the link down
        link.mend()
        # Back online, the subscriber fetches what the cache still holds (the last 20 of the
        # 100) and is told that the other 80 are lost.
        assert sub.wait_until(lambda: sub.missed(VEHICLE) > 0 and len(sub.samples()) >= 70, timeout=15.0), (
            sub.misses,
            len(sub.samples()),
        )
        assert sub.missed(VEHICLE) == 80 and sub.take_misses() == [(VEHICLE, "telemetry", 80)]
        assert seqs(sub.samples()) == [*range(50), *range(130, 150)]
        drive(tel, 150, 10)
        assert sub.wait_samples(80, timeout=10.0)
        assert seqs(sub.samples())[-10:] == list(range(150, 160))
        assert sub.misses == {(VEHICLE, "telemetry"): 80}  # the events were all delivered
    finally:
        sub.close()
        link.close()
        tel.close()


def test_a_restart_is_a_new_run_whose_start_arrives_whole(endpoint):
    tel = start_run(endpoint)
    sub = TelemetrySubscriber(consumer_config([endpoint]), VEHICLE, PREFIX)
    try:
        assert sub.wait_until(lambda: len(sub.events()) == 3, timeout=10.0)
        drive(tel, 0, 30)
        assert sub.wait_samples(30, timeout=10.0)
        tel.close()
        assert sub.wait_alive(VEHICLE, present=False, timeout=10.0)
        tel = start_run(endpoint)  # same endpoint: the consumer reconnects when it can
        drive(tel, 0, 40)  # published before the consumer is back: the cache has them
        assert sub.wait_until(lambda: len(sub.samples()) == 70 and len(sub.events()) == 6, timeout=15.0), (
            len(sub.samples()),
            len(sub.events()),
        )
        assert seqs(sub.samples()) == [*range(30), *range(40)]  # seq back to 0: a new run
        assert seqs(sub.events()) == [0, 1, 2, 0, 1, 2]
        assert sub.events()[3]["reason"] == "started" and sub.misses == {}
        assert sub.liveliness_changes == [(VEHICLE, True), (VEHICLE, False), (VEHICLE, True)]
    finally:
        sub.close()
        tel.close()


def test_a_plain_zenoh_subscriber_still_gets_every_payload(endpoint, telemetry):
    run = telemetry  # no start-up events: the plain subscriber can have no history
    session = zenoh.open(consumer_config([endpoint]))
    got: dict[str, list[dict]] = {"telemetry": [], "event": []}
    decoders = {"telemetry": decode_sample, "event": decode_event}
    subscribers = [
        session.declare_subscriber(
            f"{PREFIX}/*/v1/{stream}",
            lambda sample, stream=stream: got[stream].append(decoders[stream](sample.payload.to_bytes())),
        )
        for stream in got
    ]
    pacer = TelemetrySubscriber(consumer_config([endpoint]), VEHICLE, PREFIX)
    try:
        assert pacer.wait_until(lambda: run.subscribed(), timeout=10.0)
        drive(run, 0, 20)
        run.publish_event({"kind": "log", "level": "info", "message": "plain"})
        assert pacer.wait_until(
            lambda: len(got["telemetry"]) == 20 and len(got["event"]) == 1, timeout=10.0
        ), {k: len(v) for k, v in got.items()}
        assert seqs(got["telemetry"]) == list(range(20)) and seqs(got["event"]) == [0]
    finally:
        pacer.close()
        for subscriber in subscribers:
            subscriber.undeclare()
        session.close()


def test_history_settings_are_checked():
    with pytest.raises(ValueError, match="sample_cache must be >= 1"):
        PublisherHistory(sample_cache=0)
    with pytest.raises(ValueError, match="heartbeat_s must be >= 0.001"):
        PublisherHistory(heartbeat_s=0.0)
    with pytest.raises(ValueError, match="events must be >= 0"):
        SubscriberHistory(events=-1)
