"""The Foxglove bridge to clients of both subprotocols, connected before and after the vehicle appears.

Real Zenoh on loopback, the bridge in this process (its feed pumped by a thread),
clients speaking the Foxglove protocol over `websockets`. Every wait is on a frame
or a counter, never a sleep.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator

import pytest
from consumer_helpers import PREFIX, VEHICLE, wait_for
from foxglove_client import CLASSIC, CURRENT, FoxgloveClient
from link_cut import CuttableLink
from telemetry_helpers import START_UP, drive, start_run

from smlc_rover.consumers.feed import LiveFeed, pump
from smlc_rover.consumers.foxglove_bridge import EVENTS, SIGNAL_GROUPS, FoxgloveBridge, topic
from smlc_rover.consumers.subprotocol_front import translate_request, translate_response
from smlc_rover.telemetry.history import PublisherHistory
from smlc_rover.telemetry.zconfig import consumer_config

GRACE_S = 2.0  # the bridge holds a new vehicle's payloads this long: the test subscribes within it

STATE, EVENTS_TOPIC = topic(VEHICLE, "state"), topic(VEHICLE, EVENTS)
ALL_TOPICS = {topic(VEHICLE, group) for group in (*SIGNAL_GROUPS, EVENTS)}
ONLINE, OFFLINE = f"{VEHICLE} online", f"{VEHICLE} offline"


@pytest.fixture
def bridge(endpoint: str) -> Iterator[FoxgloveBridge]:
    """The bridge on a free port, fed from Zenoh by a pump thread until the test ends."""
    feed = LiveFeed(consumer_config([endpoint]), "*", PREFIX)
    bridge = FoxgloveBridge("127.0.0.1", 0, grace_s=GRACE_S)
    stop = threading.Event()
    worker = threading.Thread(target=pump, args=(feed, bridge.forward, stop), daemon=True)
    worker.start()
    yield bridge
    stop.set()
    worker.join(10)
    bridge.close()


def ready(client: FoxgloveClient) -> bool:
    """Subscribed and in force: the status and the run's start-up events have arrived."""
    return ONLINE in client.statuses() and {e["seq"] for e in client.received(EVENTS_TOPIC)} == {0, 1, 2}


def test_both_subprotocols_before_and_after_the_vehicle_get_status_events_and_every_sample(endpoint, bridge):
    early = {proto: FoxgloveClient(bridge.url(), proto) for proto in (CLASSIC, CURRENT)}
    clients = dict(early)
    tel = None
    try:
        for proto, client in early.items():
            assert client.ws.subprotocol == proto
            client.wait(lambda c: c.frames and c.frames[0]["op"] == "serverInfo")
        tel = start_run(endpoint)  # the vehicle appears, its start-up events go out
        drive(tel, 0, 50)  # and its samples, at once: the bridge holds them for GRACE_S
        for client in early.values():  # advertised on liveliness
            client.wait(lambda c: ALL_TOPICS <= c.advertised().keys())
            client.subscribe(STATE, EVENTS_TOPIC)
        for client in early.values():
            client.wait(ready)
        assert wait_for(lambda: bridge.forwarded == 50, timeout=10)
        late = {f"late {proto}": FoxgloveClient(bridge.url(), proto) for proto in (CLASSIC, CURRENT)}
        clients.update(late)
        for client in late.values():
            client.wait(lambda c: ALL_TOPICS <= c.advertised().keys())  # in the first frames
            client.subscribe(STATE, EVENTS_TOPIC)
            client.wait(ready)  # the status and the events, sent again for the newcomer
        drive(tel, 50, 100)
        for client in clients.values():
            client.wait(lambda c: [s["seq"] for s in c.received(STATE)][-1:] == [149])
    finally:
        for client in clients.values():
            client.close()
        if tel is not None:
            tel.close()
    assert bridge.front.classic_clients == 2
    for name, client in clients.items():
        seqs = [s["seq"] for s in client.received(STATE)]
        first = 50 if name.startswith("late") else 0  # every sample from its subscription on
        assert seqs == list(range(first, 150)), name
        by_seq = {e["seq"]: e for e in client.received(EVENTS_TOPIC)}  # a repeat has its seq
        assert [(e["kind"], e.get("to_state"), e.get("message")) for _, e in sorted(by_seq.items())] == [
            (e["kind"], e.get("to_state"), e.get("message")) for e in START_UP
        ], name
        assert client.statuses()[0] == ONLINE, name


def test_the_front_names_the_subprotocol_each_side_expects():
    head = (
        b"GET / HTTP/1.1\r\nHost: x\r\nSec-WebSocket-Protocol: foxglove.websocket.v1\r\n"
        b"Sec-WebSocket-Key: k\r\n\r\n"
    )
    request, classic = translate_request(head)
    assert classic and request == (
        b"GET / HTTP/1.1\r\nHost: x\r\nSec-WebSocket-Key: k\r\n"
        b"Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n"
    )
    both = head.replace(b"foxglove.websocket.v1", b"foxglove.websocket.v1, foxglove.sdk.v1")
    assert translate_request(both) == (both, False)  # a client that speaks the SDK's is left alone
    answer = b"HTTP/1.1 101 Switching Protocols\r\nsec-websocket-protocol: foxglove.sdk.v1\r\n\r\n"
    assert translate_response(answer) == (
        b"HTTP/1.1 101 Switching Protocols\r\nSec-WebSocket-Protocol: foxglove.websocket.v1\r\n\r\n"
    )


def test_clients_of_both_subprotocols_get_a_restarted_service_s_new_run_whole(endpoint, bridge):
    clients = {proto: FoxgloveClient(bridge.url(), proto) for proto in (CLASSIC, CURRENT)}
    for client in clients.values():  # connected, before the vehicle appears
        client.wait(lambda c: c.frames and c.frames[0]["op"] == "serverInfo")
    tel = start_run(endpoint)
    try:
        for client in clients.values():
            client.wait(lambda c: ALL_TOPICS <= c.advertised().keys())
            client.subscribe(STATE, EVENTS_TOPIC)
        for client in clients.values():
            client.wait(ready)
        drive(tel, 0, 30)
        for client in clients.values():
            client.wait(lambda c: [s["seq"] for s in c.received(STATE)][-1:] == [29])
        tel.close()
        for client in clients.values():
            client.wait(lambda c: c.statuses()[-1:] == [OFFLINE])
        tel = start_run(endpoint)  # the restart: same endpoint, a new run from seq 0
        drive(tel, 0, 40)  # at once: published before the bridge's feed is back
        for client in clients.values():
            client.wait(
                lambda c: (
                    len(c.received(STATE)) == 70
                    and c.statuses()[-1:] == [ONLINE]
                    and len(c.received(EVENTS_TOPIC, OFFLINE)) == 3
                ),
                timeout=20,
            )
    finally:
        for client in clients.values():
            client.close()
        tel.close()
    for proto, client in clients.items():
        assert [s["seq"] for s in client.received(STATE)] == [*range(30), *range(40)], proto
        new_run = client.received(EVENTS_TOPIC, OFFLINE)
        assert [(e["seq"], e["kind"], e.get("to_state"), e.get("message")) for e in new_run] == [
            (i, e["kind"], e.get("to_state"), e.get("message")) for i, e in enumerate(START_UP)
        ]


def test_a_client_is_told_how_many_samples_the_bridge_s_dropped_link_lost(endpoint):
    # The service keeps 20 samples; the bridge's Zenoh link is down while it publishes 100.
    tel = start_run(endpoint, PublisherHistory(sample_cache=20))
    link = CuttableLink(int(endpoint.rsplit(":", 1)[1]))
    feed = LiveFeed(consumer_config([link.endpoint]), "*", PREFIX)
    bridge = FoxgloveBridge("127.0.0.1", 0, grace_s=GRACE_S)
    stop = threading.Event()
    worker = threading.Thread(target=pump, args=(feed, bridge.forward, stop), daemon=True)
    worker.start()
    # A client of a vehicle already there: it connects once the bridge has its channels (one
    # connecting while they are created could be refused a subscription: the SDK's race).
    assert wait_for(lambda: ALL_TOPICS <= bridge.topics, timeout=10)
    client = FoxgloveClient(bridge.url(), CLASSIC)
    try:
        client.wait(lambda c: ALL_TOPICS <= c.advertised().keys())
        client.subscribe(STATE, EVENTS_TOPIC)
        client.wait(ready)
        drive(tel, 0, 50)
        client.wait(lambda c: [s["seq"] for s in c.received(STATE)][-1:] == [49])
        link.cut()
        client.wait(lambda c: c.statuses()[-1:] == [OFFLINE])
        assert wait_for(lambda: not tel.matched, timeout=10)
        drive(tel, 50, 100)
        link.mend()
        client.wait(lambda c: f"{VEHICLE}: 80 samples lost in transit" in c.statuses(), timeout=15)
        drive(tel, 150, 10)
        client.wait(lambda c: [s["seq"] for s in c.received(STATE)][-1:] == [159])
    finally:
        client.close()
        stop.set()
        worker.join(10)
        bridge.close()
        link.close()
        tel.close()
    assert [s["seq"] for s in client.received(STATE)] == [*range(50), *range(130, 160)]
    assert client.statuses().count(f"{VEHICLE}: 80 samples lost in transit") == 1
