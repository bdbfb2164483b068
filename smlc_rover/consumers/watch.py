"""`smlc-rover watch`: the dashboard live, redrawn in place on a terminal, as plain lines elsewhere."""

from __future__ import annotations

import sys
import threading
import time
from typing import TextIO

from smlc_rover.consumers.dashboard import Dashboard
from smlc_rover.consumers.feed import Batch

_REDRAW = "\x1b[H\x1b[J"  # cursor home, clear to the end of the screen
_HIDE_CURSOR, _SHOW_CURSOR = "\x1b[?25l", "\x1b[?25h"


class Watch:
    """Feeds batches to the dashboard and writes it every `interval` s; `once` stops after the first
    write that shows samples, their rate and the current state."""

    def __init__(
        self,
        dashboard: Dashboard,
        out: TextIO,
        *,
        screen: bool,
        interval: float,
        once: bool,
        stop: threading.Event,
        err: TextIO = sys.stderr,
    ) -> None:
        """`screen` redraws with ANSI codes (a terminal); otherwise lines are appended."""
        self.dashboard = dashboard
        self.out = out
        self.err = err
        self.screen = screen
        self.interval_ns = int(interval * 1e9)
        self.once = once
        self.stop = stop
        self._next_ns = 0

    def __enter__(self) -> Watch:
        if self.screen:
            self.out.write(_HIDE_CURSOR)
        return self

    def __exit__(self, *_exc: object) -> None:
        if self.once and not self.stop.is_set() and self.dashboard.samples:
            self._write(time.time_ns())  # the run ended before a rate was known: show what is
        if self.screen:
            self.out.write(_SHOW_CURSOR + "\n")
        self.out.flush()

    def refused(self, reason: str) -> None:
        """Say that a payload was refused (each distinct reason once)."""
        text = self.dashboard.notice(f"refused {reason}")
        if not self.screen:
            print(f"smlc-rover watch: {text}", file=self.err, flush=True)

    def consume(self, batch: Batch) -> None:
        """Update the dashboard; print notices at once (plain) and the dashboard when it is due."""
        notices = self.dashboard.update(batch)
        if not self.screen:
            for text in notices:
                self.out.write(text + "\n")
        ready = self._ready(batch.received_ns)
        if batch.received_ns >= self._next_ns and (self.screen or not self.once or ready):
            self._next_ns = batch.received_ns + self.interval_ns
            self._write(batch.received_ns)
            if self.once and ready:
                self.stop.set()
        self.out.flush()

    def _ready(self, now_ns: int) -> bool:
        """Whether samples, their rate and the current state are known, so `once` may stop (the
        cache a consumer joins with comes in a burst over a few batches: the first ones do not
        show the current state); plain `once` output waits for it too."""
        return self.dashboard.samples > 0 and self.dashboard.current(now_ns)

    def _write(self, now_ns: int) -> None:
        """The whole screen, or one line per vehicle."""
        if self.screen:
            self.out.write(_REDRAW + self.dashboard.screen(now_ns) + "\n")
        else:
            for line in self.dashboard.plain_lines(now_ns):
                self.out.write(line + "\n")
