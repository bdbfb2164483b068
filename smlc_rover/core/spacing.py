"""Constant time-headway spacing policy (paper eqs. 43-44) and the cruise speed error."""

from __future__ import annotations

from dataclasses import dataclass

from smlc_rover.core.types import Kinematics
from smlc_rover.settings import require_in


@dataclass(frozen=True)
class SpacingPolicy:
    """Desired gap z = d0 + h v (eq. 43 with a standstill distance d0; the paper has d0 = 0)."""

    headway: float = 1.0
    standstill: float = 1.0

    def __post_init__(self) -> None:
        require_in(self.headway, "headway", 0.0, 60.0, "s")
        require_in(self.standstill, "standstill", 0.0, 100.0, "m")

    def error(self, gap: float, speed: float) -> float:
        """e = gap - d0 - h v (eq. 44 generalised by d0), gap = x_lead - x."""
        return gap - self.standstill - self.headway * speed

    def errors(self, lead: Kinematics, ego: Kinematics) -> tuple[float, float, float]:
        """(e, e', e'') of eq. 44 and its first two derivatives."""
        h = self.headway
        e = self.error(lead.position - ego.position, ego.speed)
        de = (lead.speed - ego.speed) - h * ego.accel
        dde = (lead.accel - ego.accel) - h * ego.jerk
        return (e, de, dde)


def speed_errors(set_speed: float, ego: Kinematics) -> tuple[float, float, float]:
    """(e, e', e'') for cruise: e = v_set - v, a second-order error for the same SMLC machinery."""
    return (set_speed - ego.speed, -ego.accel, -ego.jerk)
