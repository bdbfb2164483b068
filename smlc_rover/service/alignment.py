"""Ego and lead estimates brought to one instant: the control step's, on the companion's clock.

Each sender stamps its samples with its own clock: ArduPilot its boot time, the lead its
own (in smlc-sitl's JSON backend the scenario's), and they arrive with their own delays.
Combining the newest ego estimate with the newest lead estimate as they stand compares two
different instants. Here each track's clock offset is the smallest (arrival - stamp) seen
over the last `window` s (the sample that travelled fastest), so `now - offset` is "now"
on that sender's clock; the estimate is predicted along its own kinematics from its last
stamp to there, plus the sender's `*_delay` (how old its value already was at its stamp),
by at most `max_horizon` s. Pure: times are passed in.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from smlc_rover.core.types import Kinematics
from smlc_rover.settings import require_in


@dataclass(frozen=True)
class AlignmentConfig:
    """Prediction of both estimates to the control instant (see the module docstring)."""

    enabled: bool = True
    window: float = 2.0
    max_horizon: float = 0.2
    ego_delay: float = 0.0
    lead_delay: float = 0.0

    def __post_init__(self) -> None:
        require_in(self.window, "window", 0.05, 600.0, "s")
        require_in(self.max_horizon, "max_horizon", 0.0, 2.0, "s")
        for key in ("ego_delay", "lead_delay"):
            require_in(getattr(self, key), key, 0.0, 1.0, "s")


class ClockOffset:
    """Sliding-window minimum of (arrival - stamp): one sender's clock against ours."""

    def __init__(self, window: float) -> None:
        self.window = window
        self._mins: deque[tuple[float, float]] = deque()  # (arrival, offset), offsets rising

    def add(self, arrival: float, stamp: float) -> None:
        """A sample stamped `stamp` (sender clock) arrived at `arrival` (our clock)."""
        offset = arrival - stamp
        while self._mins and self._mins[-1][1] >= offset:
            self._mins.pop()
        self._mins.append((arrival, offset))
        while self._mins[0][0] < arrival - self.window:
            self._mins.popleft()

    @property
    def value(self) -> float | None:
        """The offset (our time - sender time) [s], None before the first sample."""
        return self._mins[0][1] if self._mins else None

    def reset(self) -> None:
        """Forget the sender's clock (it restarted)."""
        self._mins.clear()


def predict(k: Kinematics, horizon: float) -> Kinematics:
    """The state `horizon` s later along a constant jerk (Taylor series of the chain)."""
    h = horizon
    return Kinematics(
        k.position + h * (k.speed + h * (k.accel / 2 + h * k.jerk / 6)),
        k.speed + h * (k.accel + h * k.jerk / 2),
        k.accel + h * k.jerk,
        k.jerk,
    )


def aligned(
    k: Kinematics | None,
    last_time: float | None,
    offset: float | None,
    now: float,
    delay: float,
    max_horizon: float,
) -> Kinematics | None:
    """`k` (estimated at sender time `last_time`) predicted to our instant `now`."""
    if k is None or last_time is None or offset is None:
        return k
    horizon = min(max_horizon, max(0.0, now - offset - last_time + delay))
    return predict(k, horizon) if horizon > 0 else k
