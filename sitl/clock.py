"""When a control period ends: on the wall clock (real time, sped up) or on an acknowledgement (lockstep).

Simulation time itself is periods * dt (see World); these clocks only pace it.

Lockstep: a period that delivered the vehicle's LOCAL_POSITION_NED to the controller
ends when the controller acknowledges it, with a SYSTEM_TIME whose time_boot_ms is at
least that position's (its clock has reached the period and its work is done); a period
that delivered none (rate, dropped frame, outage) ends at once. The wall clock never
ends a period: it only re-sends a batch nobody has acknowledged yet (`resend`) and,
once the controller has acknowledged once, declares it dead after `timeout`.
"""

from __future__ import annotations

import time

from sitl.config import ClockConfig

RESYNC_LAG = 0.5
"""A real-time clock that falls this far behind [s] drops the backlog instead of racing."""


class LockstepStalled(RuntimeError):
    """The controller in charge of lockstep stopped acknowledging periods."""


class RealTimeClock:
    """Periods of dt / speedup wall seconds; acknowledgements do not end a period."""

    lockstep = False

    def __init__(self, dt: float, speedup: float) -> None:
        self.period = dt / speedup
        self._end = 0.0

    def start(self) -> None:
        """Start pacing from now."""
        self._end = time.monotonic()

    def begin_period(self, awaited_ms: int | None) -> None:
        """Open the next period (what was delivered does not matter in real time)."""
        self._end += self.period
        now = time.monotonic()
        if now - self._end > RESYNC_LAG:
            self._end = now + self.period

    def acknowledge(self, time_boot_ms: int) -> None:
        """Acknowledgements have no effect in real time."""

    def period_over(self) -> bool:
        """Whether the period's wall time is up."""
        return time.monotonic() >= self._end

    def remaining(self) -> float:
        """Wall seconds left in the period."""
        return max(0.0, self._end - time.monotonic())

    def resend_due(self) -> bool:
        """Real time never re-sends."""
        return False


class LockstepClock:
    """A period ends when the position it delivered is acknowledged; the wall clock only watches."""

    lockstep = True

    def __init__(self, timeout: float, resend: float) -> None:
        self.timeout = timeout
        self.resend = resend
        self.acknowledged_ms = -1
        self.peer = "the controller"
        """Who acknowledges (named in the dead-peer error); the endpoint sets it."""
        self._awaited_ms: int | None = None
        self._delivered_ms = -1
        """The newest position delivered so far: no acknowledgement counts beyond it."""
        self._since = self._sent = time.monotonic()

    def start(self) -> None:
        """Nothing to do: lockstep does not follow the wall clock."""

    def begin_period(self, awaited_ms: int | None) -> None:
        """Open a period that waits for `awaited_ms` to be acknowledged (None: for nothing)."""
        self._awaited_ms = awaited_ms
        if awaited_ms is not None:
            self._delivered_ms = max(self._delivered_ms, awaited_ms)
        self._since = self._sent = time.monotonic()

    def acknowledge(self, time_boot_ms: int) -> None:
        """The controller's clock reached `time_boot_ms`. Stale acknowledgements change
        nothing, and none reaches past the awaited period: each period needs its own."""
        time_boot_ms = min(time_boot_ms, self._delivered_ms)
        self.acknowledged_ms = max(self.acknowledged_ms, time_boot_ms)

    def period_over(self) -> bool:
        """Whether the period's position is acknowledged; raises LockstepStalled on a dead peer."""
        awaited = self._awaited_ms
        if awaited is None or self.acknowledged_ms >= awaited:
            return True
        waited = time.monotonic() - self._since
        if self.acknowledged_ms >= 0 and self.timeout > 0 and waited > self.timeout:
            raise LockstepStalled(
                f"lockstep: {self.peer} has not acknowledged t={awaited / 1000:.3f} s for "
                f"{waited:.1f} s (its last acknowledgement: t={self.acknowledged_ms / 1000:.3f} s)"
                ": it is gone"
            )
        return False

    def remaining(self) -> float:
        """Wall seconds until the next re-send or timeout check."""
        return max(0.0, self._sent + self.resend - time.monotonic())

    def resend_due(self) -> bool:
        """Whether the period's batch has waited `resend` wall seconds unacknowledged (re-arms)."""
        if self.resend <= 0 or time.monotonic() < self._sent + self.resend:
            return False
        self._sent = time.monotonic()
        return True


def make_clock(config: ClockConfig) -> RealTimeClock | LockstepClock:
    """The clock the configuration asks for."""
    if config.lockstep:
        return LockstepClock(config.lockstep_timeout, config.lockstep_resend)
    return RealTimeClock(config.dt, config.speedup)
