"""`smlc-rover record` over real Zenoh sessions on loopback: SIGTERM mid-run, channels, loss, refusals."""

from __future__ import annotations

import json
import re
import signal
import threading
import time
from pathlib import Path

import zenoh
from consumer_helpers import (
    PREFIX,
    VEHICLE,
    Cli,
    Publisher,
    free_endpoint,
    full_sample,
    stamped,
    wait_for,
)
from link_cut import CuttableLink
from mcap.reader import make_reader
from telemetry_helpers import drive, start_run

from smlc_rover.consumers.feed import Batch, LiveFeed
from smlc_rover.consumers.record import METADATA_NAME, McapRecorder, record, summary_lines
from smlc_rover.telemetry.history import PublisherHistory
from smlc_rover.telemetry.schema import SAMPLE_FIELDS, decode_event, decode_sample, encode
from smlc_rover.telemetry.zconfig import consumer_config, peer_config


def read_mcap(path: Path) -> tuple[list[tuple[str, str, str, str, bytes, int, int]], dict, list]:
    """(topic, message encoding, schema name, schema encoding, data, log time, sequence) of every
    message, the schemas by name, and the metadata records."""
    with path.open("rb") as fh:
        reader = make_reader(fh)
        messages = [
            (ch.topic, ch.message_encoding, sc.name, sc.encoding, m.data, m.log_time, m.sequence)
            for sc, ch, m in reader.iter_messages()
        ]
        schemas = {s.name: s for s in reader.get_summary().schemas.values()}
        metadata = [(m.name, m.metadata) for m in reader.iter_metadata()]
    return messages, schemas, metadata


def test_sigterm_mid_run_keeps_every_received_sample(tmp_path, telemetry, zconf):
    out = tmp_path / "run.mcap"
    with (
        Cli("record", "--out", out, "--zenoh-config", zconf, "--prefix", PREFIX) as cli,
        Publisher(telemetry) as publisher,
    ):
        cli.wait_line(lambda line: line.startswith("recording"), timeout=30)
        assert wait_for(lambda: telemetry.matched, timeout=10)
        publisher.start()
        assert wait_for(lambda: telemetry.published >= 300, timeout=10)
        cli.proc.send_signal(signal.SIGTERM)
        status, lines, stderr = cli.finish(timeout=15)
        written = int(re.search(r"wrote (\d+) samples", lines[-1]).group(1)) if status == 0 else -1
        # The publisher goes on after the recorder stops (its worker puts every 5 ms, and the
        # recorder may be gone within that): the recorder stopped mid-run if it goes past.
        still_publishing = wait_for(lambda: telemetry.published > written, timeout=10)
    assert status == 0, stderr
    report = lines[-1]
    assert "0 samples dropped" in report and "0 payloads refused" in report
    assert 300 <= written and still_publishing, "the recorder must have been stopped mid-run"

    messages, schemas, metadata = read_mcap(out)
    assert len(messages) == written
    assert {m[:4] for m in messages} == {
        (f"{PREFIX}/{VEHICLE}/v1/telemetry", "json", "smlc.telemetry.sample.v1", "jsonschema")
    }
    received = [decode_sample(m[4]) for m in messages]
    assert [s["seq"] for s in received] == list(range(written))  # nothing received is missing
    assert [m[6] for m in messages] == list(range(written))
    for sample in received:
        assert {k: sample[k] for k in full_sample()} == full_sample(sample["seq"])
    log_times = [m[5] for m in messages]
    assert log_times == sorted(log_times) and abs(log_times[-1] / 1e9 - time.time()) < 60
    schema = json.loads(schemas["smlc.telemetry.sample.v1"].data)
    assert set(schema["properties"]) == {f.name for f in SAMPLE_FIELDS}
    assert dict(metadata)[METADATA_NAME][f"{PREFIX}/{VEHICLE}/v1/telemetry:written"] == str(written)


def test_channels_per_key_loss_restarts_and_refusals(tmp_path, endpoint, telemetry):
    other = free_endpoint()  # a second "service" that numbers its samples itself
    foreign = zenoh.open(peer_config([other]))
    raw = foreign.declare_publisher(f"{PREFIX}/rover9/v1/telemetry")
    refusals: list[str] = []
    feed = LiveFeed(consumer_config([endpoint, other]), "*", PREFIX, on_refused=refusals.append)
    recorder = McapRecorder(tmp_path / "two.mcap", PREFIX)
    stop = threading.Event()
    worker = threading.Thread(target=record, args=(feed, recorder, stop))
    worker.start()
    try:
        assert wait_for(lambda: telemetry.matched and raw.matching_status.matching, timeout=10)
        for step in range(20):
            telemetry.publish_sample(full_sample(step))
        telemetry.publish_event(
            {
                "kind": "transition",
                "time": 0.2,
                "from_state": "STANDBY",
                "to_state": "ACTIVE",
                "reason": "armed in MANUAL",
            }
        )
        for seq in (0, 1, 2, 5, 6, 0, 1):  # 3 and 4 lost, then a restart
            raw.put(encode(stamped(full_sample(seq), seq, vehicle="rover9")))
        raw.put(encode(stamped(full_sample(), 7, vehicle="rover9") | {"schema": "v9"}))
        rover9 = f"{PREFIX}/rover9/v1/telemetry"
        assert wait_for(
            lambda: recorder.totals() == (27, 2) and feed.refused == 1 and recorder.totals("event")[0] == 1,
            timeout=10,
        ), recorder.counts
    finally:
        stop.set()
        worker.join(10)
        raw.undeclare()
        foreign.close()
    assert not worker.is_alive()
    assert (recorder.counts[rover9].missed, recorder.counts[rover9].restarts) == (2, 1)
    assert refusals == [f"{rover9}: unknown telemetry schema 'v9' (known: v1)"]

    messages, schemas, metadata = read_mcap(recorder.path)
    by_topic: dict[str, list] = {}
    for message in messages:
        by_topic.setdefault(message[0], []).append(message)
    assert set(by_topic) == {f"{PREFIX}/{VEHICLE}/v1/telemetry", f"{PREFIX}/{VEHICLE}/v1/event", rover9}
    assert [decode_sample(m[4])["seq"] for m in by_topic[rover9]] == [0, 1, 2, 5, 6, 0, 1]
    (event,) = by_topic[f"{PREFIX}/{VEHICLE}/v1/event"]
    assert event[1:4] == ("json", "smlc.telemetry.event.v1", "jsonschema")
    assert decode_event(event[4])["reason"] == "armed in MANUAL"
    event_schema = json.loads(schemas["smlc.telemetry.event.v1"].data)
    assert {"kind", "to_state", "reason", "level", "message"} <= set(event_schema["properties"])
    assert "to_state" not in event_schema["required"]
    counts = dict(metadata)[METADATA_NAME]
    assert (counts[f"{rover9}:missed"], counts[f"{rover9}:restarts"], counts["refused"]) == ("2", "1", "1")
    report = summary_lines(recorder, feed.refused)
    assert f"  {rover9}: 7 written, 2 missed (seq gaps), 1 restarts" in report
    assert report[-1].startswith("wrote 27 samples and 1 events")


def test_record_stops_after_duration_and_names_a_bad_config(tmp_path, zconf):
    out = tmp_path / "empty.mcap"
    with Cli("record", "--out", out, "--zenoh-config", zconf, "--duration", "0.5") as cli:
        status, lines, stderr = cli.finish(timeout=30)
    assert status == 0, stderr
    assert lines[-1].startswith("wrote 0 samples and 0 events")
    assert read_mcap(out)[0] == []

    bad = tmp_path / "bad.json5"
    bad.write_text("{ mode: ")
    with Cli("record", "--out", tmp_path / "x.mcap", "--zenoh-config", bad) as cli:
        status, _, stderr = cli.finish(timeout=30)
    assert status == 2 and "bad.json5" in stderr and "invalid" in stderr


def test_losses_in_transit_are_counted_per_channel_and_kept_in_the_file(tmp_path):
    recorder = McapRecorder(tmp_path / "lost.mcap", PREFIX)
    samples = [stamped(full_sample(seq), seq) for seq in (*range(5), *range(85, 90))]
    recorder.write(Batch(time.time_ns(), samples, [], frozenset({VEHICLE}), ((VEHICLE, "telemetry", 80),)))
    recorder.close()
    topic = f"{PREFIX}/{VEHICLE}/v1/telemetry"
    assert summary_lines(recorder, 0)[0] == f"  {topic}: 10 written, 80 missed (seq gaps), 80 lost in transit"
    counts = dict(read_mcap(recorder.path)[2])[METADATA_NAME]
    assert (counts[f"{topic}:missed"], counts[f"{topic}:lost_in_transit"]) == ("80", "80")


def test_a_dropped_link_is_filled_from_the_cache_and_the_rest_reported_lost(tmp_path):
    # The service keeps 20 samples; the recorder's link is down while it publishes 100.
    endpoint = free_endpoint()
    tel = start_run(endpoint, PublisherHistory(sample_cache=20))
    link = CuttableLink(int(endpoint.rsplit(":", 1)[1]))
    feed = LiveFeed(consumer_config([link.endpoint]), VEHICLE, PREFIX)
    recorder = McapRecorder(tmp_path / "cut.mcap", PREFIX)
    stop = threading.Event()
    worker = threading.Thread(target=record, args=(feed, recorder, stop))
    worker.start()
    try:
        assert wait_for(lambda: tel.matched and recorder.totals("event")[0] == 3, timeout=10)
        drive(tel, 0, 50)
        assert wait_for(lambda: recorder.totals() == (50, 0), timeout=10)
        link.cut()
        assert wait_for(lambda: not tel.matched, timeout=10)
        drive(tel, 50, 100)
        link.mend()
        assert wait_for(lambda: recorder.totals() == (70, 80), timeout=15), (
            recorder.totals(),
            dict(recorder.lost),
        )
        drive(tel, 150, 10)
        assert wait_for(lambda: recorder.totals() == (80, 80), timeout=10), recorder.totals()
    finally:
        stop.set()
        worker.join(10)
        link.close()
        tel.close()
    topic = f"{PREFIX}/{VEHICLE}/v1/telemetry"
    assert summary_lines(recorder, feed.refused)[1] == (
        f"  {topic}: 80 written, 80 missed (seq gaps), 80 lost in transit"
    )
    messages, _, metadata = read_mcap(recorder.path)
    seqs = [decode_sample(m[4])["seq"] for m in messages if m[0] == topic]
    assert seqs == [*range(50), *range(130, 160)]
    counts = dict(metadata)[METADATA_NAME]
    assert (counts[f"{topic}:missed"], counts[f"{topic}:lost_in_transit"]) == ("80", "80")
