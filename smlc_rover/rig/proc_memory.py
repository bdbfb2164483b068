"""Resident memory of a process from /proc/PID/status: one reader for the benchmarks and the soak."""

from __future__ import annotations

import re
from pathlib import Path


def memory_mb(pid: int) -> dict[str, float]:
    """Resident memory now (`rss_mb`) and at its peak (`peak_rss_mb`) [MiB]; {} if the process
    is gone (or /proc is not there)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return {}
    kb = dict(re.findall(r"^(VmRSS|VmHWM):\s+(\d+) kB", status, re.MULTILINE))
    names = {"VmRSS": "rss_mb", "VmHWM": "peak_rss_mb"}
    return {names[key]: int(value) / 1024 for key, value in kb.items()}
