"""Short text sparklines for the terminal dashboard."""

from __future__ import annotations

import math
from collections.abc import Iterable

BARS = "▁▂▃▄▅▆▇█"


def sparkline(values: Iterable[float | None], width: int) -> str:
    """The last `width` values as bar characters scaled to their own range; gaps for missing ones."""
    recent = list(values)[-width:]
    finite = [v for v in recent if v is not None and math.isfinite(v)]
    if not finite:
        return " " * len(recent)
    low, high = min(finite), max(finite)
    span = high / 2 - low / 2  # halved: finite for any two finite values
    top = len(BARS) - 1
    out = []
    for v in recent:
        if v is None or not math.isfinite(v):
            out.append(" ")
        else:
            out.append(BARS[round((v / 2 - low / 2) / span * top) if span > 0 else top // 2])
    return "".join(out)
