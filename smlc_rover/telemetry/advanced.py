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

import zenoh
import zenoh.ext as zext

from smlc_rover.telemetry.history import PublisherHistory


def declare_publisher(
    session: zenoh.Session, key: str, cache: int, history: PublisherHistory, priority: zenoh.Priority
) -> zext.AdvancedPublisher:
    """An advanced JSON publisher on `key` that drops rather than waits, caching `cache` payloads."""
    return zext.declare_advanced_publisher(
        session,
        key,
        encoding=zenoh.Encoding.APPLICATION_JSON,
        congestion_control=zenoh.CongestionControl.DROP,
        priority=priority,
        cache=zext.CacheConfig(cache),
        sample_miss_detection=zext.MissDetectionConfig(
            heartbeat=history.heartbeat_s, sporadic_heartbeat=None
        ),
        publisher_detection=True,
    )


def declare_subscriber(
    session: zenoh.Session,
    key: str,
    count: int,
    recovery: bool,
    on_sample: Callable[[zenoh.Sample], None],
    on_miss: Callable[[zext.Miss], None],
) -> tuple[zext.AdvancedSubscriber[None], zext.SampleMissListener[None]]:
    """An advanced subscriber on `key` asking each publisher for `count` cached payloads (none
    with 0), recovering misses if `recovery`, and its miss listener."""
    history = zext.HistoryConfig(detect_late_publishers=True, max_samples=count) if count > 0 else None
    heal = zext.RecoveryConfig(periodic_queries=None, heartbeat=True) if recovery else None
    subscriber = zext.declare_advanced_subscriber(session, key, on_sample, history=history, recovery=heal)
    return subscriber, subscriber.sample_miss_listener(on_miss)


def source_of(sample: zenoh.Sample) -> str | None:
    """The id of the publisher that sent `sample` (as a Miss names it), None if it has none."""
    info = sample.source_info
    return None if info is None or info.source_id is None else str(info.source_id)
