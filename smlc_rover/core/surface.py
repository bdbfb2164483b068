"""The sliding surface (paper eq. 12) and the smoothed sign function (eq. 41)."""

from __future__ import annotations

from collections.abc import Sequence
from math import comb
from operator import mul


def surface_coefficients(order: int, lam: float) -> tuple[float, ...]:
    """Coefficients of (d/dt + lambda)^(n-1) applied to e: C(n-1, k) lambda^(n-1-k) for e^(k)."""
    if order < 1:
        raise ValueError(f"system order must be >= 1, got {order}")
    m = order - 1
    return tuple(comb(m, k) * lam ** (m - k) for k in range(m + 1))


def sliding_surface(derivatives: Sequence[float], coefficients: Sequence[float]) -> float:
    """s = sum_k coefficients[k] * e^(k) (eq. 12); e.g. n = 3: s = e'' + 2 lambda e' + lambda^2 e."""
    if len(derivatives) < len(coefficients):
        raise ValueError(f"the surface needs {len(coefficients)} error derivatives, got {len(derivatives)}")
    return sum(map(mul, coefficients, derivatives))


def smooth_sign(s: float, chi: float) -> float:
    """sgn(s) := s / (|s| + chi) (eq. 41), the paper's chattering-free sign."""
    return s / (abs(s) + chi)
