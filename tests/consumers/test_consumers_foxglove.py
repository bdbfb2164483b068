"""`smlc-rover foxglove`: a WebSocket client on loopback sees the channels advertised and the data."""

from __future__ import annotations

import json
import re
import signal
import time

from consumer_helpers import PREFIX, VEHICLE, Cli, Publisher, full_sample, wait_for
from foxglove_client import CURRENT, advertised, messages, until
from websockets.sync.client import connect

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
        with connect(url, subprotocols=[CURRENT], open_timeout=10) as ws:
            assert ws.subprotocol == CURRENT
            telemetry.publish_event({"kind": "log", "level": "info", "message": "hello fox"})
            publisher.start()
            topics = {f"/{VEHICLE}/{group}" for group in (*SIGNAL_GROUPS, EVENTS)}
            frames = until(ws, lambda got: topics <= advertised(got).keys())
            assert frames[0]["op"] == "serverInfo"
            channels = advertised(frames)
            for name, channel in channels.items():
                assert (channel["encoding"], channel["schemaEncoding"]) == ("json", "jsonschema")
                group = name.rsplit("/", 1)[1]
                if group != EVENTS:
                    assert set(json.loads(channel["schema"])["properties"]) == set(SIGNAL_GROUPS[group])
            subscriptions = {i: name for i, name in enumerate(sorted(topics))}
            ws.send(
                json.dumps(
                    {
                        "op": "subscribe",
                        "subscriptions": [
                            {"id": i, "channelId": channels[name]["id"]} for i, name in subscriptions.items()
                        ],
                    }
                )
            )
            # Samples of every signal group arriving show the subscription in force; the event
            # sent before it is replayed on subscribing, this one arrives live.
            frames = until(ws, lambda got: len({data[1] for data in messages(got)}) == len(topics) - 1)
            telemetry.publish_event({"kind": "log", "level": "warning", "message": "fox 2"})
            frames += until(
                ws,
                lambda got: any(
                    subscriptions[m[1]].endswith(EVENTS) and b"fox 2" in m[3] for m in messages(got)
                ),
            )
            publisher.stop()
            telemetry.close()
            offline = until(ws, lambda got: any(f.get("op") == "status" for f in got if isinstance(f, dict)))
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
    status_frame = next(f for f in offline if isinstance(f, dict) and f.get("op") == "status")
    assert status_frame["message"] == f"{VEHICLE} offline"


def test_signal_groups_cover_every_sample_field_once():
    grouped = [name for names in SIGNAL_GROUPS.values() for name in names if name != "time"]
    assert sorted(grouped) == sorted(
        f.name for f in SAMPLE_FIELDS if f.name not in ("schema", "vehicle", "time")
    )
