"""SIGTERM ends a console script's command as Ctrl-C does: what it started is stopped."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

from process_helpers import Cli


def children(pid: int) -> list[int]:
    """The live child processes of `pid` (started from any of its threads)."""
    found = []
    for listing in Path(f"/proc/{pid}/task").glob("*/children"):
        try:
            found += [int(child) for child in listing.read_text().split()]
        except OSError:  # the thread ended meanwhile
            pass
    return found


def alive(pid: int) -> bool:
    """Whether `pid` exists and is not a zombie."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def wait_until(condition, timeout: float) -> bool:
    """Poll `condition` until it holds or `timeout` s pass."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


def test_sigterm_stops_a_rig_and_the_sitl_it_started():
    soak = Cli("soak", "--minutes", "30", watch="stderr")
    sitl = None
    try:
        assert wait_until(lambda: bool(children(soak.proc.pid)), 60.0), soak.other_so_far()
        (sitl,) = children(soak.proc.pid)
        soak.proc.send_signal(signal.SIGTERM)
        assert soak.proc.wait(timeout=60) == 143
        assert wait_until(lambda: not alive(sitl), 10.0), f"the SITL (pid {sitl}) outlived the rig"
        soak.wait_line(lambda line: line == "stopped by SIGTERM", 10.0)
    finally:
        if soak.proc.poll() is None:
            soak.proc.kill()
            soak.proc.wait()
        if sitl is not None and alive(sitl):  # the failure being tested: leave no orphan
            os.kill(sitl, signal.SIGKILL)
