"""The service's clocks, injected as simple-pid injects `time_fn`: one clock per run.

On a vehicle the loop runs on the companion's monotonic clock. Against a lockstep
SITL it runs on the vehicle's own clock, the newest time stamp of the ego messages, so
that a slow machine makes a run slower, never different: timeouts, heartbeats, rate
requests and checkpoints then all count simulated seconds.
"""

from __future__ import annotations

import time
from typing import Protocol


class ServiceClock(Protocol):
    """What the loop needs of a clock: the time [s], and the vehicle times it hears."""

    def __call__(self) -> float:
        """Seconds on this clock."""
        ...

    def observe(self, vehicle_time: float) -> None:
        """An ego message stamped `vehicle_time` [s] has arrived."""
        ...


class MonotonicClock:
    """The companion computer's monotonic clock (vehicle time stamps do not move it)."""

    def __call__(self) -> float:
        """time.monotonic()."""
        return time.monotonic()

    def observe(self, vehicle_time: float) -> None:
        """Ignored: the companion's clock runs on its own."""


class VehicleClock:
    """The vehicle's clock as last heard: the newest ego time stamp [s] (0 before any)."""

    def __init__(self) -> None:
        self._now = 0.0

    def __call__(self) -> float:
        """The newest vehicle time seen."""
        return self._now

    def observe(self, vehicle_time: float) -> None:
        """Advance to `vehicle_time`; an older stamp never moves the clock back."""
        if vehicle_time > self._now:
            self._now = vehicle_time
