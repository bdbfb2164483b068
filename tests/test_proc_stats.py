"""The /proc readers of the benchmarks and the soak: CPU time and resident memory."""

from __future__ import annotations

import os
import time

import pytest

from smlc_rover.proc_stats import cpu_seconds, memory_mb

pytestmark = pytest.mark.skipif(not os.path.exists("/proc/self/stat"), reason="needs Linux /proc")


def test_cpu_seconds_follows_the_process_cpu_clock():
    """Burn 0.3 s of CPU: /proc's user + system time moves with time.process_time (its
    10 ms ticks aside), not with the children's columns next to them."""
    pid = os.getpid()
    before, clock = cpu_seconds(pid), time.process_time()
    while time.process_time() - clock < 0.3:
        pass
    burnt = time.process_time() - clock
    assert cpu_seconds(pid) - before == pytest.approx(burnt, abs=0.05)


def test_memory_of_this_process_and_of_none():
    figures = memory_mb(os.getpid())
    assert 0 < figures["rss_mb"] <= figures["peak_rss_mb"]
    assert memory_mb(2**22 + 1) == {}  # above the kernel's largest pid: no such process
