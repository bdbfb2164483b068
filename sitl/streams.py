"""Message streams of one system: an interval per message, scheduled on simulation time.

Each stream keeps its next due time and advances it by its interval, so the mean
rate is exact at any interval; a message is due at most once per control period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

EPS = 1e-9


@dataclass
class Stream:
    """A message's default and current interval [s] (inf: off) and when it is next due."""

    default: float
    interval: float
    next_due: float = 0.0


class StreamSet:
    """Ordered streams by message name; the order is the emission order within a period."""

    def __init__(self, rates_hz: dict[str, float], dt: float) -> None:
        self.dt = dt
        intervals = {name: self._interval(rate) for name, rate in rates_hz.items()}
        self._streams = {name: Stream(i, i) for name, i in intervals.items()}

    def _interval(self, rate_hz: float) -> float:
        """The interval of a rate, at least one control period (inf for rate 0)."""
        return math.inf if rate_hz <= 0 else max(self.dt, 1.0 / rate_hz)

    def __contains__(self, name: str) -> bool:
        return name in self._streams

    def due(self, t: float) -> list[str]:
        """The messages due in the period starting at t, in order; advances their schedule."""
        names = []
        now, later = t + EPS, t + 0.5 * self.dt
        for name, s in self._streams.items():
            if now >= s.next_due and s.interval != math.inf:
                names.append(name)
                s.next_due = max(s.next_due + s.interval, later)
        return names

    def rewind(self, t: float) -> None:
        """Make every stream due at t (the world restarted at t), keeping the intervals."""
        for s in self._streams.values():
            s.next_due = t

    def interval_us(self, name: str) -> int:
        """The current interval in microseconds (-1: off), as MESSAGE_INTERVAL reports it."""
        interval = self._streams[name].interval
        return -1 if math.isinf(interval) else round(interval * 1e6)

    def set_interval_us(self, name: str, interval_us: float, t: float) -> None:
        """Apply MAV_CMD_SET_MESSAGE_INTERVAL: -1 off, 0 default, > 0 that interval (>= dt)."""
        s = self._streams[name]
        if interval_us < 0:
            s.interval = math.inf
        elif interval_us == 0:
            s.interval = s.default
        else:
            s.interval = max(self.dt, interval_us * 1e-6)
        s.next_due = t
