"""The telemetry's history settings: what a service caches and what a consumer asks it for.

Plain data (no Zenoh import), so the command line can build them cheaply;
advanced.py applies them with zenoh-ext.
"""

from __future__ import annotations

from dataclasses import dataclass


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
