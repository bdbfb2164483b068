"""When the service acts: the control step's deadline and dt, and the periodic chores
(heartbeat, checkpoint); time in, decisions out, no I/O."""

from __future__ import annotations


class Periodic:
    """A chore due once per `period`, first at `first`, then `period` after it was last done."""

    def __init__(self, first: float, period: float) -> None:
        self._next = first
        self._period = period

    def due(self, now: float) -> bool:
        """True (and the next deadline set) when the chore is due at `now`."""
        if now < self._next:
            return False
        self._next = now + self._period
        return True


class StepSchedule:
    """The control step's deadline: every period on the timer trigger; otherwise on every new
    position, or a grace after the last step without one (one period; two in lockstep, so
    that a batch read in two parts never makes a step of its own). Also the controller's dt."""

    def __init__(self, period: float, trigger: str, lockstep: bool) -> None:
        self.period = period
        self.timer = trigger == "timer"
        self._grace = 2 * period if lockstep else period
        self._next = 0.0
        self._last_time: float | None = None

    def start(self, now: float) -> None:
        """The first step is due at `now` (the loop starts)."""
        self._next = now

    def wait(self, now: float) -> float:
        """How long the loop may wait for input before the next deadline [s]."""
        return max(0.0, min(self.period, self._next - now))

    def due(self, now: float, new_position: bool) -> int | None:
        """None when no step is due; else the number of whole periods missed before this one
        (timer trigger; a step more than a period late starts the schedule anew)."""
        if not self.timer:
            if not (new_position or now >= self._next):
                return None
            self._next = now + self._grace
            return 0
        if now < self._next:
            return None
        late = now - self._next
        if late <= self.period:
            self._next += self.period
            return 0
        self._next = now + self.period
        return int(late / self.period)

    def restart(self) -> None:
        """Forget the last control time (entering ACTIVE: the first step uses one period)."""
        self._last_time = None

    def dt(self, vehicle_time: float | None, new_position: bool) -> float | None:
        """The controller's dt: the period (timer) or the vehicle-time step since the last
        control step (ego_position, lockstep); None when there is nothing new to act on."""
        if self.timer:
            return self.period
        if not new_position or vehicle_time is None:
            return None
        last, self._last_time = self._last_time, vehicle_time
        if last is None:
            return self.period
        dt = vehicle_time - last
        return dt if 0 < dt <= 1.0 else None
