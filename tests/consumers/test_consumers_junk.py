"""Junk on the telemetry and truth keys (red team): refused and counted, never raised into a
reader, never growing a consumer's memory, never pushing out a sample not yet read."""

from __future__ import annotations

import json
import time

import zenoh
from consumer_helpers import PREFIX, VEHICLE, free_endpoint, full_sample, wait_for

from smlc_rover.consumers.feed import REASONS_REPORTED, LiveFeed
from smlc_rover.rig.truth_tap import TruthTap
from smlc_rover.telemetry import TelemetrySubscriber
from smlc_rover.telemetry.keys import vehicle_keys
from smlc_rover.telemetry.schema import SCHEMA_VERSION, encode
from smlc_rover.telemetry.zconfig import consumer_config, peer_config

TELEMETRY_KEY = f"{PREFIX}/{VEHICLE}/v1/telemetry"


def _foreign_publisher(key: str, listen: tuple[str, ...] = (), connect: tuple[str, ...] = ()):
    """A stranger's session and plain publisher on `key`."""
    session = zenoh.open(peer_config(listen, connect))
    return session, session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)


def test_junk_truth_records_are_refused_and_the_tap_still_reads_the_valid_ones():
    tap = TruthTap(PREFIX, VEHICLE)
    session, publisher = _foreign_publisher(vehicle_keys(PREFIX, VEHICLE).truth, connect=(tap.endpoint,))
    valid = {
        "seq": 0,
        "vehicle": VEHICLE,
        "time": 1.5,
        "physics_time": 1.5,
        "wall_time": 1.7e9,
        **dict.fromkeys(("ego_position", "ego_speed", "ego_accel", "lead_position"), 0.0),
        **dict.fromkeys(("lead_speed", "lead_accel", "gap", "throttle"), 0.0),
    }
    junk = [b"{not json", b'{"time": ' + b"1" * 5000 + b"}", json.dumps({**valid, "time": "x"}).encode()]
    junk.append(json.dumps({**valid, "vehicle": "other"}).encode())
    try:
        assert wait_for(lambda: publisher.matching_status.matching, timeout=10)
        for payload in [*junk, json.dumps(valid).encode()]:
            publisher.put(payload)
        assert tap.wait_last(1.5, timeout=10)  # decoding the junk raised before (red team)
        assert [(r.time, r.gap) for r in tap.take()] == [(1.5, 0.0)]
        assert tap.refused == len(junk)
    finally:
        publisher.undeclare()
        session.close()
        tap.close()


def test_a_flood_of_distinct_refusals_reports_a_bounded_number_of_reasons():
    endpoint = free_endpoint()
    session, publisher = _foreign_publisher(TELEMETRY_KEY, listen=(endpoint,))
    reported: list[str] = []
    feed = LiveFeed(consumer_config([endpoint]), "*", PREFIX, on_refused=reported.append)
    flood = 3 * REASONS_REPORTED
    try:
        assert wait_for(lambda: publisher.matching_status.matching, timeout=10)
        for i in range(flood):  # each refused for its own (long) value
            publisher.put(encode({"schema": f"x{i}" + "A" * 10_000, "seq": 0, "vehicle": VEHICLE}))
        deadline = time.monotonic() + 20
        while feed.refused < flood and time.monotonic() < deadline:
            feed.poll(0.05)
        assert feed.refused == flood
    finally:
        publisher.undeclare()
        feed.close()
        session.close()
    assert len(reported) == REASONS_REPORTED
    assert max(map(len, reported)) < 300  # the value quoted cut, not 10 KB a line


def test_junk_never_pushes_out_a_sample_not_yet_read():
    endpoint = free_endpoint()
    session, publisher = _foreign_publisher(TELEMETRY_KEY, listen=(endpoint,))
    sub = TelemetrySubscriber(consumer_config([endpoint]), "*", PREFIX, max_items=10)
    counter = zenoh.open(consumer_config([endpoint]))  # counts arrivals without reading
    arrived: list[bytes] = []
    watch = counter.declare_subscriber(
        TELEMETRY_KEY, lambda sample: arrived.append(sample.payload.to_bytes())
    )
    valid = [
        encode({**full_sample(i), "schema": SCHEMA_VERSION, "seq": i, "vehicle": VEHICLE}) for i in range(6)
    ]
    junk = [b"{not json"] * 50
    try:
        for _ in range(100):  # until both hear it: then they hear all that follow
            publisher.put(valid[0])
            if sub.wait_samples(1, timeout=0.1) and wait_for(lambda: valid[0] in arrived, timeout=0.1):
                break
        sub.take_samples()
        for payload in valid[1:] + junk:
            publisher.put(payload)
        assert wait_for(lambda: arrived[-50:] == junk and valid[5] in arrived, timeout=10)
        assert sub.wait_until(lambda: len(sub.rejected) == len(junk), timeout=10)
        seqs = [s["seq"] for s in sub.samples()]
        assert [seq for seq in seqs if seq > 0] == list(range(1, 6))  # none pushed out unread
    finally:
        watch.undeclare()
        counter.close()
        sub.close()
        publisher.undeclare()
        session.close()
