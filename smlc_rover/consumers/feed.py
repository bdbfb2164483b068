"""The live consumers' input: a TelemetrySubscriber drained in batches stamped with their receive time.

Zenoh callbacks stay inside TelemetrySubscriber (decode and append under a lock,
nothing else); everything here runs in the consumer's own thread, so writing a
file or a socket never holds up Zenoh.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from smlc_rover.telemetry.history import SubscriberHistory
from smlc_rover.telemetry.keys import DEFAULT_PREFIX, WILDCARD_VEHICLE
from smlc_rover.telemetry.subscriber import TelemetrySubscriber
from smlc_rover.telemetry.zconfig import ConfigSource

POLL_S = 0.05


@dataclass(frozen=True, slots=True)
class Batch:
    """What arrived since the previous poll: decoded samples and events, who is alive now, the
    (vehicle, stream, count) losses zenoh-ext reported meanwhile, and the simulator's truth
    records (only from a feed opened with `truth`)."""

    received_ns: int
    samples: list[dict[str, Any]]
    events: list[dict[str, Any]]
    alive: frozenset[str]
    misses: tuple[tuple[str, str, int], ...] = ()
    truth: tuple[dict[str, Any], ...] = ()


REASONS_REPORTED = 100
"""Distinct refusal reasons a feed reports (and remembers); the rest are counted."""


class LiveFeed:
    """Telemetry of one vehicle (or all, with `*`) as batches; payloads it cannot decode are refused."""

    def __init__(
        self,
        zenoh_config: ConfigSource = None,
        vehicle: str = WILDCARD_VEHICLE,
        prefix: str = DEFAULT_PREFIX,
        *,
        on_refused: Callable[[str], None] | None = None,
        history: SubscriberHistory | None = None,
        truth: bool = False,
    ) -> None:
        """Subscribe (ZenohConfigError or KeyExprError say what is wrong); `on_refused` hears each
        distinct reason once; `history` says what to ask a publisher's cache for; with `truth`,
        the simulator's truth records come too."""
        self.subscriber = TelemetrySubscriber(zenoh_config, vehicle, prefix, history=history, truth=truth)
        self.keys = self.subscriber.keys
        self.refused = 0
        self._reasons: set[str] = set()
        self._on_refused = on_refused

    def poll(self, timeout: float) -> Batch:
        """Wait up to `timeout` s for a sample, then take everything that has arrived."""
        self.subscriber.wait_samples(1, timeout)
        return self._take()

    def close(self) -> Batch:
        """Close the subscription and return what arrived since the last poll, so nothing is lost."""
        self.subscriber.close()
        return self._take()

    def _take(self) -> Batch:
        """Drain the subscriber's samples, events and refusals."""
        rejected = self.subscriber.rejected
        while rejected:  # only this thread pops; Zenoh's thread appends
            self._refuse(rejected.popleft())
        return Batch(
            time.time_ns(),
            self.subscriber.take_samples(),
            self.subscriber.take_events(),
            frozenset(self.subscriber.alive()),
            tuple(self.subscriber.take_misses()),
            tuple(self.subscriber.take_truth()),
        )

    def _refuse(self, reason: str) -> None:
        """Count one refused payload; report its reason the first time it is seen (the first
        REASONS_REPORTED distinct ones: a flood of junk, each refused for its own value, is
        only counted beyond them)."""
        self.refused += 1
        if reason not in self._reasons and len(self._reasons) < REASONS_REPORTED:
            self._reasons.add(reason)
            if self._on_refused is not None:
                self._on_refused(reason)


def pump(
    feed: LiveFeed,
    consume: Callable[[Batch], None],
    stop: threading.Event,
    duration: float | None = None,
    poll_s: float = POLL_S,
) -> None:
    """Hand `consume` a batch per poll until `stop` is set or `duration` s pass, then the last one
    (taken after the subscription is closed)."""
    deadline = None if duration is None else time.monotonic() + duration
    try:
        while not stop.is_set():
            wait = poll_s if deadline is None else min(poll_s, deadline - time.monotonic())
            if wait <= 0:
                break
            consume(feed.poll(wait))
    finally:
        last = feed.close()
    consume(last)
