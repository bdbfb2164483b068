"""Resident memory and CPU time of a process from /proc: one reader for the benchmarks (the
SITL's lockstep bench among them) and the soak."""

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


CLOCK_TICKS = 100  # os.sysconf("SC_CLK_TCK") on Linux


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far [s] (/proc/PID/stat, in 10 ms ticks)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS
