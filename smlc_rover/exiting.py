"""How the console scripts end: flush, then exit without finalizing the interpreter; and
SIGTERM ends a command as Ctrl-C does, so that its `finally` blocks stop what it started.

Zenoh's native threads can still call into Python while the interpreter finalizes, and
that aborts the process ("FATAL: exception not rethrown", SIGABRT) after a run that
ended cleanly: seen once in four `smlc-rover soak` runs on a loaded core, with every
session closed. By then all work is done and every stream is flushed here, so skipping
finalization loses nothing and the exit status is the command's own.
"""

from __future__ import annotations

import logging
import os
import signal
import sys
from collections.abc import Callable
from types import FrameType


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread as Ctrl-C's KeyboardInterrupt is (a rig killed
    with SIGTERM left its SITL running, orphaned, for about 30 s)."""


def _terminate(_signum: int, _frame: FrameType | None) -> None:
    """The default SIGTERM handler of a console script."""
    raise Terminated


def run_and_exit(main: Callable[[], int]) -> None:
    """Run a console script's `main` (SIGTERM raising Terminated, unless the command installs
    a stop of its own), flush logs and output, and exit with its status: 130 after Ctrl-C,
    143 after SIGTERM."""
    signal.signal(signal.SIGTERM, _terminate)
    try:
        code = main()
    except KeyboardInterrupt as stop:
        code = 143 if isinstance(stop, Terminated) else 130
        print("stopped by SIGTERM" if code == 143 else "interrupted", file=sys.stderr)
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (BrokenPipeError, ValueError):  # a closed pipe or stream: nothing to keep
            pass
    os._exit(code)
