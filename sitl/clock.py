"""When a control period ends: on the wall clock (real time, sped up) or on a command (lockstep).

Simulation time itself is periods * dt (see World); these clocks only pace it.
"""

from __future__ import annotations

import math
import time

from sitl.config import ClockConfig

RESYNC_LAG = 0.5
"""A real-time clock that falls this far behind [s] drops the backlog instead of racing."""


class RealTimeClock:
    """Periods of dt / speedup wall seconds; commands do not end a period."""

    lockstep = False

    def __init__(self, dt: float, speedup: float) -> None:
        self.period = dt / speedup
        self._end = 0.0

    def start(self) -> None:
        """Start pacing from now."""
        self._end = time.monotonic()

    def begin_period(self) -> None:
        """Open the next period."""
        self._end += self.period
        now = time.monotonic()
        if now - self._end > RESYNC_LAG:
            self._end = now + self.period

    def period_over(self, commanded: bool) -> bool:
        """Whether the period's wall time is up."""
        return time.monotonic() >= self._end

    def remaining(self) -> float:
        """Wall seconds left in the period."""
        return max(0.0, self._end - time.monotonic())


class LockstepClock:
    """A period ends when its throttle command arrives, or after `timeout` wall s (0: never)."""

    lockstep = True

    def __init__(self, timeout: float) -> None:
        self.timeout = timeout
        self._deadline = math.inf

    def start(self) -> None:
        """Nothing to do: lockstep does not follow the wall clock."""

    def begin_period(self) -> None:
        """Open the next period and arm the timeout."""
        self._deadline = time.monotonic() + self.timeout if self.timeout > 0 else math.inf

    def period_over(self, commanded: bool) -> bool:
        """Whether the command arrived or the timeout expired."""
        return commanded or time.monotonic() >= self._deadline

    def remaining(self) -> float:
        """Wall seconds until the timeout (inf without one)."""
        return max(0.0, self._deadline - time.monotonic())


def make_clock(config: ClockConfig) -> RealTimeClock | LockstepClock:
    """The clock the configuration asks for."""
    if config.lockstep:
        return LockstepClock(config.lockstep_timeout)
    return RealTimeClock(config.dt, config.speedup)
