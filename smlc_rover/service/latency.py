"""Step latency of the control loop, kept as a 1 us histogram: O(1) per step, no allocation.

The service logs its summary when it stops, so a benchmark or an operator learns
p50/p99/max without telemetry, whatever the run length (the summary scans the bins:
it is for the end of a run, not for the 100 Hz loop).
"""

from __future__ import annotations

import math

BIN_US = 1.0
"""Width of a bin [us]: percentiles are exact to this."""
TOP_US = 50_000.0
"""Latencies at or above this [us] share the last bin (the maximum is kept exactly)."""


class LatencyHistogram:
    """Counts of step latencies [us] in BIN_US bins, plus the exact maximum."""

    def __init__(self) -> None:
        self._bins = [0] * int(TOP_US / BIN_US + 1)
        self.count = 0
        self.max_us = 0.0

    def add(self, latency_us: float) -> None:
        """Count one step's latency (non-finite or negative values are ignored)."""
        if not 0.0 <= latency_us < math.inf:
            return
        self._bins[min(len(self._bins) - 1, int(latency_us / BIN_US))] += 1
        self.count += 1
        if latency_us > self.max_us:
            self.max_us = latency_us

    def percentile(self, p: float) -> float:
        """The p-th percentile [us] (upper edge of its bin; NaN with no steps)."""
        if self.count == 0:
            return math.nan
        rank, seen, last = max(1, math.ceil(p / 100.0 * self.count)), 0, len(self._bins) - 1
        for index, n in enumerate(self._bins):
            seen += n
            if seen >= rank:
                return self.max_us if index == last else min((index + 1) * BIN_US, self.max_us)
        return self.max_us

    def summary(self) -> dict[str, float]:
        """steps, p50_us, p99_us, max_us."""
        return {
            "steps": self.count,
            "p50_us": self.percentile(50),
            "p99_us": self.percentile(99),
            "max_us": self.max_us,
        }
