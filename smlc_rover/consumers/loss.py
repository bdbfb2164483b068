"""Loss accounting from the telemetry's per-stream sequence numbers."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class SeqCounter:
    """Counts received payloads, missed ones (gaps in `seq`) and restarts (`seq` going back)."""

    received: int = 0
    missed: int = 0
    restarts: int = 0
    last: int | None = None

    def observe(self, seq: int) -> int:
        """Account for one payload's `seq`; return how many were missed just before it."""
        self.received += 1
        gap = 0
        if self.last is not None:
            if seq <= self.last:
                self.restarts += 1
            else:
                gap = seq - self.last - 1
        self.missed += gap
        self.last = seq
        return gap
