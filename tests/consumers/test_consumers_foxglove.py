"""`smlc-rover foxglove`: a WebSocket client on loopback sees the channels advertised and the data."""

from __future__ import annotations

import json
import re
import signal
import time

from consumer_helpers import PREFIX, VEHICLE, Cli, Publisher, full_sample, wait_for
from foxglove_client import CURRENT, FoxgloveClient, messages

from smlc_rover.consumers.foxglove_bridge import EVENTS, SIGNAL_GROUPS
from smlc_rover.telemetry.schema import SAMPLE_FIELDS


def test_bridge_advertises_each_group_and_delivers_the_samples(telemetry, zconf):
    with (
        Cli("foxglove", "--port", "0", "--zenoh-config", zconf, "--prefix", PREFIX) as cli,
        Publisher(telemetry) as publisher,
    ):
        banner = cli.wait_line(lambda line: line.startswith("Foxglove WebSocket on"), timeout=30)
        url = re.search(r"ws://127\.0\.0\.1:\d+", banner).group(0)
        assert wait_for(lambda: telemetry.matched, timeout=10)
        client = FoxgloveClient(url, CURRENT)
        try:
            assert client.ws.subprotocol == CURRENT
            telemetry.publish_event({"kind": "log", "level": "info", "message": "hello fox"})
            publisher.start()
            topics = {f"/{VEHICLE}/{group}" for group in (*SIGNAL_GROUPS, EVENTS)}
            client.wait(lambda c: topics <= c.advertised().keys())
            assert client.frames[0]["op"] == "serverInfo"
            for name, channel in client.advertised().items():
                assert (channel["encoding"], channel["schemaEncoding"]) == ("json", "jsonschema")
                group = name.rsplit("/", 1)[1]
                if group != EVENTS:
                    assert set(json.loads(channel["schema"])["properties"]) == set(SIGNAL_GROUPS[group])
            client.subscribe(*sorted(topics))
            subscriptions = client.topics
            # Samples of every signal group arriving show the subscription in force; the event
            # sent before it is replayed on subscribing, this one arrives live.
            client.wait(lambda c: len({data[1] for data in messages(c.frames)}) == len(topics) - 1)
            telemetry.publish_event({"kind": "log", "level": "warning", "message": "fox 2"})
            client.wait(
                lambda c: any(
                    subscriptions[m[1]].endswith(EVENTS) and b"fox 2" in m[3] for m in messages(c.frames)
                )
            )
            publisher.stop()
            before_close = len(client.statuses())
            telemetry.close()
            client.wait(lambda c: len(c.statuses()) > before_close)
            frames, offline = client.frames, client.statuses()[before_close:]
        finally:
            client.close()
        cli.proc.send_signal(signal.SIGINT)
        status, lines, stderr = cli.finish(timeout=10)
    assert status == 0, stderr
    assert re.fullmatch(r"forwarded \d+ samples; 0 payloads refused", lines[-1])
    by_time = {full_sample(step)["time"]: full_sample(step) for step in range(telemetry.published)}
    events = [json.loads(m[3]) for m in messages(frames) if subscriptions[m[1]].endswith(EVENTS)]
    assert sorted({(e["seq"], e["message"]) for e in events}) == [(0, "hello fox"), (1, "fox 2")]
    for _, sub_id, log_time, payload in messages(frames):
        group = subscriptions[sub_id].rsplit("/", 1)[1]
        if group == EVENTS:
            continue
        message = json.loads(payload)
        assert set(message) == set(SIGNAL_GROUPS[group])
        sent = by_time[message["time"]]
        assert {k: v for k, v in message.items() if k != "seq"} == {
            k: sent[k] for k in SIGNAL_GROUPS[group] if k != "seq"
        }
        assert abs(log_time / 1e9 - time.time()) < 60
    assert offline[0] == f"{VEHICLE} offline"


def test_signal_groups_cover_every_sample_field_once():
    grouped = [name for names in SIGNAL_GROUPS.values() for name in names if name != "time"]
    assert sorted(grouped) == sorted(
        f.name for f in SAMPLE_FIELDS if f.name not in ("schema", "vehicle", "time")
    )
