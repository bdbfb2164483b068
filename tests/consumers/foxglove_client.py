"""A test client of the Foxglove WebSocket protocol (either subprotocol) over `websockets`."""

from __future__ import annotations

import json
import re
import struct
import time
from collections.abc import Callable
from contextlib import ExitStack

from websockets.sync.client import ClientConnection, connect

CLASSIC = "foxglove.websocket.v1"  # @foxglove/ws-protocol's default, older Foxglove Studio
CURRENT = "foxglove.sdk.v1"  # what foxglove-sdk's server speaks
MESSAGE_DATA = 1  # binary opcode: uint32 subscription id, uint64 log time, payload
REFUSAL = re.compile(r"Unknown channel ID: (\d+)")
"""foxglove-sdk's error status to a subscription of a channel it has not registered for the
client. Its server sends a channel's advertisement before it registers the channel
(ConnectedClient::advertise_channels), so a client that subscribes at once can be told
this about a channel it was just advertised: the client subscribes again, at most
RESUBSCRIBE_MAX times a channel, and never for a channel it was not advertised."""
RESUBSCRIBE_MAX = 3


def until(
    ws: ClientConnection, done: Callable[[list], bool], timeout: float = 10.0, frames: list | None = None
) -> list:
    """Every frame received (JSON ops as dicts, binary as bytes) until `done(frames)` holds,
    appended to `frames` if given."""
    frames = [] if frames is None else frames
    deadline = time.monotonic() + timeout
    while not done(frames):
        remaining = deadline - time.monotonic()
        assert remaining > 0, f"timed out; got {[f for f in frames if isinstance(f, dict)]}"
        frame = ws.recv(timeout=remaining)
        frames.append(json.loads(frame) if isinstance(frame, str) else frame)
    return frames


def advertised(frames: list) -> dict[str, dict]:
    """The channels advertised so far, by topic."""
    return {
        ch["topic"]: ch
        for f in frames
        if isinstance(f, dict) and f["op"] == "advertise"
        for ch in f["channels"]
    }


def messages(frames: list) -> list[tuple[int, int, int, bytes]]:
    """(opcode, subscription id, log time, payload) of the binary message-data frames."""
    return [
        (*struct.unpack_from("<BIQ", f), f[13:])
        for f in frames
        if isinstance(f, bytes) and f[0] == MESSAGE_DATA
    ]


class FoxgloveClient:
    """One connection: every frame it has received, and what its subscriptions delivered."""

    def __init__(self, url: str, subprotocol: str) -> None:
        self._stack = ExitStack()
        self.ws = self._stack.enter_context(connect(url, subprotocols=[subprotocol], open_timeout=10))
        self.frames: list = []
        self.topics: dict[int, str] = {}  # subscription id -> topic
        self._channel_ids: dict[int, int] = {}  # subscription id -> channel id
        self._checked = 0  # frames looked at for refused subscriptions
        self.refusals: list[int] = []  # channel ids refused (REFUSAL), each subscribed again

    def wait(self, done: Callable[[FoxgloveClient], bool], timeout: float = 10.0) -> None:
        """Receive frames until `done(self)` holds (subscribing again where the server refused
        a channel it had advertised: see REFUSAL)."""

        def check(_: list) -> bool:
            self._subscribe_refused_again()
            return done(self)

        until(self.ws, check, timeout, self.frames)

    def _subscribe_refused_again(self) -> None:
        """Send again each subscription the server refused (REFUSAL) since the last look; an
        AssertionError names a refusal of a channel never advertised, or refused too often."""
        for frame in self.frames[self._checked :]:
            refused = (
                isinstance(frame, dict) and frame["op"] == "status" and REFUSAL.fullmatch(frame["message"])
            )
            if not refused:
                continue
            channel = int(refused.group(1))
            assert channel in {c["id"] for c in self.advertised().values()}, f"refused unadvertised {channel}"
            self.refusals.append(channel)
            assert self.refusals.count(channel) <= RESUBSCRIBE_MAX, (
                f"channel {channel} refused again and again"
            )
            self._send_subscriptions({i: c for i, c in self._channel_ids.items() if c == channel})
        self._checked = len(self.frames)

    def subscribe(self, *topics: str) -> None:
        """Subscribe to advertised `topics`, numbering the subscriptions from 0."""
        channels = self.advertised()
        first = len(self.topics)
        new = {first + i: topic for i, topic in enumerate(topics)}
        self.topics.update(new)
        ids = {i: channels[topic]["id"] for i, topic in new.items()}
        self._channel_ids.update(ids)
        self._send_subscriptions(ids)

    def _send_subscriptions(self, channel_ids: dict[int, int]) -> None:
        """One subscribe op for {subscription id: channel id} (nothing if empty)."""
        if channel_ids:
            subscriptions = [{"id": i, "channelId": c} for i, c in channel_ids.items()]
            self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))

    def advertised(self) -> dict[str, dict]:
        """The channels advertised to this client so far, by topic."""
        return advertised(self.frames)

    def received(self, topic: str, after_status: str | None = None) -> list[dict]:
        """The JSON messages delivered on `topic`, in order (only those after the last status
        message `after_status`, if given)."""
        frames = self.frames
        if after_status is not None:
            at = [
                i
                for i, f in enumerate(frames)
                if isinstance(f, dict) and f.get("op") == "status" and f["message"] == after_status
            ]
            frames = frames[at[-1] + 1 :] if at else []
        return [json.loads(m[3]) for m in messages(frames) if self.topics.get(m[1]) == topic]

    def statuses(self) -> list[str]:
        """The status messages received, in order, but for the server's refusals of a
        subscription, which `wait` answers and keeps in `refusals` (see REFUSAL)."""
        return [
            f["message"]
            for f in self.frames
            if isinstance(f, dict) and f["op"] == "status" and not REFUSAL.fullmatch(f["message"])
        ]

    def close(self) -> None:
        self._stack.close()
