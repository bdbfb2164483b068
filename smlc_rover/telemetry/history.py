"""zenoh-ext's advanced publisher and subscriber as the telemetry uses them: cache, history, misses.

The publisher keeps the recent samples and the run's events in a cache, sends a
heartbeat so a subscriber can tell that it missed even the last payload, and
announces itself (publisher detection) so subscribers fetch a new run's cache as
soon as it starts. A subscriber asks every publisher it finds for its cache on
joining (history), fetches what it missed from the cache (recovery) and hears how
many samples were lost for good (miss listener). Plain Zenoh publishers and
subscribers interoperate with both: they just get none of this.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import zenoh
import zenoh.ext as zext


def _at_least(value: float, low: float, name: str) -> None:
    """Raise ValueError naming `name` unless `value` >= `low`."""
    if not value >= low:
        raise ValueError(f"telemetry history: {name} must be >= {low:g}, got {value!r}")


@dataclass(frozen=True, slots=True)
class PublisherHistory:
    """What the service keeps for late joiners and recovery, per stream."""

    sample_cache: int = 500  # the recent samples (5 s at the paper's 0.01 s period)
    event_cache: int = 1000  # the run's events: a run with more keeps the latest ones
    heartbeat_s: float = 0.5  # period of the miss-detection heartbeat (a few bytes per stream)

    def __post_init__(self) -> None:
        """Refuse a cache below one payload or a heartbeat period that is not positive."""
        _at_least(self.sample_cache, 1, "sample_cache")
        _at_least(self.event_cache, 1, "event_cache")
        _at_least(self.heartbeat_s, 0.001, "heartbeat_s")


@dataclass(frozen=True, slots=True)
class SubscriberHistory:
    """What a consumer asks a publisher for when it joins or finds a new run."""

    samples: int = 500  # cached samples asked for, per publisher (the cache may hold fewer)
    events: int = 1000  # cached events asked for, per publisher
    recovery: bool = True  # fetch samples missed in transit from the cache while it has them

    def __post_init__(self) -> None:
        """Refuse negative counts."""
        _at_least(self.samples, 0, "samples")
        _at_least(self.events, 0, "events")


def declare_publisher(session: zenoh.Session, key: str, cache: int, history: PublisherHistory,
                      priority: zenoh.Priority) -> zext.AdvancedPublisher:
    """An advanced JSON publisher on `key` that drops rather than waits, caching `cache` payloads."""
    return zext.declare_advanced_publisher(
        session, key, encoding=zenoh.Encoding.APPLICATION_JSON,
        congestion_control=zenoh.CongestionControl.DROP, priority=priority,
        cache=zext.CacheConfig(cache),
        sample_miss_detection=zext.MissDetectionConfig(heartbeat=history.heartbeat_s,
                                                       sporadic_heartbeat=None),
        publisher_detection=True)


def declare_subscriber(session: zenoh.Session, key: str, count: int, recovery: bool,
                       on_sample: Callable[[zenoh.Sample], None],
                       on_miss: Callable[[zext.Miss], None]
                       ) -> tuple[zext.AdvancedSubscriber[None], zext.SampleMissListener[None]]:
    """An advanced subscriber on `key` asking each publisher for `count` cached payloads (none
    with 0), recovering misses if `recovery`, and its miss listener."""
    history = (zext.HistoryConfig(detect_late_publishers=True, max_samples=count) if count > 0
               else None)
    heal = zext.RecoveryConfig(periodic_queries=None, heartbeat=True) if recovery else None
    subscriber = zext.declare_advanced_subscriber(session, key, on_sample, history=history,
                                                  recovery=heal)
    return subscriber, subscriber.sample_miss_listener(on_miss)


def source_of(sample: zenoh.Sample) -> str | None:
    """The id of the publisher that sent `sample` (as a Miss names it), None if it has none."""
    info = sample.source_info
    return None if info is None or info.source_id is None else str(info.source_id)
