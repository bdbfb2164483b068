"""External disturbance d(t) acting on the plant's highest derivative (paper eq. 45)."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Disturbance:
    """d(t) = offset + amplitude sin(frequency t + phase) + step_size [t >= step_time].

    The paper's Scenario 1 is offset 1, amplitude 0.25, frequency 1 rad/s (eq. 45).
    The step is for fault injection; step_time < 0 disables it.
    """

    offset: float = 1.0
    amplitude: float = 0.25
    frequency: float = 1.0
    phase: float = 0.0
    step_time: float = -1.0
    step_size: float = 0.0

    def __call__(self, t: float) -> float:
        d = self.offset + self.amplitude * math.sin(self.frequency * t + self.phase)
        if 0.0 <= self.step_time <= t:
            d += self.step_size
        return d
