"""Injected faults: time windows, link drop/latency/outage, lead-sensor dropout, NaN sensors,
a stuck accelerometer.

Pure and seeded, so a run with faults is as repeatable as one without. Times are
simulation seconds; windows are half-open [start, end).
"""

from __future__ import annotations

import random

from sitl.config import FaultConfig, NanSensor, StuckAccel, Window

NAN_SENSORS: tuple[NanSensor, ...] = ("none", "position", "speed", "accel", "range")
STUCK_ACCEL: tuple[StuckAccel, ...] = ("none", "zero", "frozen")


class Windows:
    """A set of [start, end) time windows that can grow at run time."""

    def __init__(self, windows: tuple[Window, ...] = ()) -> None:
        self._windows = list(windows)

    def active(self, t: float) -> bool:
        """Whether t falls in a window (asked for every frame: no windows is the usual case)."""
        return bool(self._windows) and any(start <= t < end for start, end in self._windows)

    def remaining(self, t: float) -> float:
        """Seconds left in the window containing t (0 outside every window)."""
        return max((end - t for start, end in self._windows if start <= t < end), default=0.0)

    def add(self, start: float, length: float) -> None:
        """Open a window of `length` seconds at `start` (length <= 0 ends the ones running)."""
        if length > 0:
            self._windows.append((start, start + length))
        else:
            self._windows = [(s, min(e, start)) for s, e in self._windows if s < start]


class LinkFaults:
    """What the link does to each frame: drop it (probability, outage) or delay it (latency)."""

    def __init__(self, config: FaultConfig, seed: int) -> None:
        self.drop_probability = config.drop_probability
        self.latency = config.latency
        self.outages = Windows(config.outages)
        self._rng = random.Random(seed)

    def lossless(self, t: float) -> bool:
        """Whether every frame crossing at time t gets through with no draw: no drop
        probability, no outage (`passes` would say True for each, using no random number)."""
        return self.drop_probability == 0.0 and not self.outages.active(t)

    def passes(self, t: float) -> bool:
        """Whether one frame crossing the link at time t gets through."""
        if self.outages.active(t):
            return False
        return self.drop_probability == 0.0 or self._rng.random() >= self.drop_probability


class SensorFaults:
    """Which sensors fail when: the lead sensor drops out; one sensor reads NaN in its windows;
    the ego accelerometer reads 0 or holds its last value in its windows (valid, finite)."""

    def __init__(self, config: FaultConfig) -> None:
        self.lead_dropouts = Windows(config.lead_dropouts)
        self.nan_sensor: NanSensor = config.nan_sensor
        self.nan_windows = Windows(config.nan_windows)
        self.stuck_accel: StuckAccel = config.stuck_accel
        self.stuck_windows = Windows(config.stuck_accel_windows)
        self._frozen: float | None = None

    def reported_accel(self, t: float, accel: float) -> float | None:
        """The acceleration the ego's IMU reports at time t instead of `accel` while it is
        stuck (0, or the value it read when the window opened), None when it is not stuck."""
        if self.stuck_accel == "none" or not self.stuck_windows.active(t):
            self._frozen = None
            return None
        if self.stuck_accel == "zero":
            return 0.0
        if self._frozen is None:
            self._frozen = accel
        return self._frozen

    def lead_visible(self, t: float) -> bool:
        """Whether the lead is seen (its messages and the range sensor) at time t."""
        return not self.lead_dropouts.active(t)

    def failed(self, t: float) -> NanSensor | None:
        """The sensor reading NaN at time t, if any (one sensor fails at a time)."""
        if self.nan_sensor == "none" or not self.nan_windows.active(t):
            return None
        return self.nan_sensor
