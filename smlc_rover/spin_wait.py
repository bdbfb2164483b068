"""Waiting for sockets to become readable, optionally polling for a short while first.

Two processes that take turns over loopback (a lockstep SITL and its controller) each
sleep in select() while the other works. On a VM that deschedules idle vCPUs, waking a
sleeper costs tens of microseconds on both sides, the sender's sendto included: measured
here, a UDP round trip between two processes takes 84 us when both sleep and 9 us when the
receiver polls (select with a zero timeout) instead. A bounded spin buys that back for the
price of the CPU it burns; it helps only when the peer runs on another core, so it is
turned off when this process may use one CPU only, and it yields the core after every
poll: without that, on a loaded 2-core machine the lockstep rig ran 2-3.5x slower.
"""

from __future__ import annotations

import os
import select
import time
from collections.abc import Sequence


def usable_spin(spin: float) -> float:
    """`spin` [s] if this process may run on more than one CPU, else 0 (with one CPU the
    peer cannot run while we poll: a spin would only delay it)."""
    return spin if spin > 0 and len(os.sched_getaffinity(0)) > 1 else 0.0


def select_readable(fds: Sequence[int], timeout: float, spin: float = 0.0) -> list[int]:
    """The fds readable within `timeout` s ([] when none): polled without sleeping for up to
    `spin` s first, then waited for in select() for the rest of the timeout."""
    now = time.perf_counter()
    deadline, spin_end = now + timeout, now + min(spin, timeout)
    while time.perf_counter() < spin_end:
        if ready := select.select(fds, [], [], 0)[0]:
            return ready
        os.sched_yield()  # a process waiting for this core runs first (the peer, when loaded)
    return select.select(fds, [], [], max(0.0, deadline - time.perf_counter()))[0]
