"""A token bucket: how the telemetry limits the queries it answers, over all peers."""

from __future__ import annotations

import math
import time
from collections.abc import Callable


class TokenBucket:
    """Allows `rate` takes per second on average, in bursts of up to `burst`; not thread-safe
    (the caller serialises takes)."""

    def __init__(self, rate: float, burst: float, clock: Callable[[], float] = time.monotonic) -> None:
        """Start full, so the first `burst` takes succeed at once; refuse a rate that is not
        finite and positive or a burst below one take."""
        if not (0 < rate < math.inf and 1 <= burst < math.inf):
            raise ValueError(f"token bucket: need finite 0 < rate and 1 <= burst, got {rate!r}, {burst!r}")
        self.rate = rate
        self.burst = burst
        self._clock = clock
        self._tokens = burst
        self._last = clock()

    def take(self) -> bool:
        """Take one token if there is one; tokens refill at `rate` per second up to `burst`."""
        now = self._clock()
        self._tokens = min(self.burst, self._tokens + (now - self._last) * self.rate)
        self._last = now
        if self._tokens < 1:
            return False
        self._tokens -= 1
        return True
