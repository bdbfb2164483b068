"""How the console scripts end: flush, then exit without finalizing the interpreter.

Zenoh's native threads can still call into Python while the interpreter finalizes, and
that aborts the process ("FATAL: exception not rethrown", SIGABRT) after a run that
ended cleanly: seen once in four `smlc-rover soak` runs on a loaded core, with every
session closed. By then all work is done and every stream is flushed here, so skipping
finalization loses nothing and the exit status is the command's own.
"""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Callable


def run_and_exit(main: Callable[[], int]) -> None:
    """Run a console script's `main`, flush logs and output, and exit with its status."""
    code = main()
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (BrokenPipeError, ValueError):  # a closed pipe or stream: nothing to keep
            pass
    os._exit(code)
