"""Logs that cannot flood: a repeated line is let through once per interval, with a count.

A hostile peer can make a line repeat at the rate it sends (pymavlink logs "sig mismatch"
for every badly signed frame: 12 051 lines in 17 s in the issue's test). The filter keys
records by logger and message with its numbers masked ("state stale for 0.21 s" and
"... 0.23 s" are one kind, two different transitions two), passes the first of each kind,
drops repeats for `interval` seconds and tags the next one that passes with how many were.
A record may name its kind itself (`extra={"repeat_key": ...}`: a peer's address, which
masking would make every address alike); `pending` says what was dropped since, at stop.
"""

from __future__ import annotations

import argparse
import logging
import re
import time
from collections.abc import Callable

DEFAULT_INTERVAL = 10.0
"""Seconds between two lines of the same kind (the commands' --log-repeat-interval)."""
MAX_KEYS = 1024
"""Kinds remembered at most (a flood of distinct messages cannot grow the table)."""
_NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?")


class RepeatFilter(logging.Filter):
    """Pass a record only if its kind has not passed within `interval` seconds."""

    def __init__(
        self, interval: float = DEFAULT_INTERVAL, clock: Callable[[], float] = time.monotonic
    ) -> None:
        super().__init__()
        self.interval = interval
        self.clock = clock
        self._kinds: dict[tuple[str, str], tuple[float, int]] = {}  # last passed, dropped since
        self._examples: dict[tuple[str, str], str] = {}  # the last message of each kind

    def filter(self, record: logging.LogRecord) -> bool:
        """False for a repeat within the interval; the next one passing says how many were."""
        if self.interval <= 0:
            return True
        text = _message(record)  # formatted once: a flood drops thousands of records
        key = (record.name, getattr(record, "repeat_key", None) or _NUMBER.sub("#", text))
        now = self.clock()
        last, dropped = self._kinds.get(key, (None, 0))
        if last is not None and now - last < self.interval:
            self._kinds[key] = (last, dropped + 1)
            self._examples[key] = text
            return False
        if dropped and last is not None:
            record.msg = f"{record.msg} [{dropped} more like this in {now - last:.0f} s]"
        if key not in self._kinds and len(self._kinds) >= MAX_KEYS:
            self._examples.pop(forgotten := next(iter(self._kinds)), None)
            self._kinds.pop(forgotten)
        self._kinds[key] = (now, 0)
        return True

    def pending(self) -> list[str]:
        """The last dropped message of each kind, tagged with how many were dropped, and the
        counts reset: what the log owes its reader when the program stops."""
        now, lines = self.clock(), []
        for key, (last, dropped) in self._kinds.items():
            if dropped:
                lines.append(f"{self._examples[key]} [{dropped} more like this in {now - last:.0f} s]")
                self._kinds[key] = (last, 0)
        self._examples.clear()
        return lines


def _message(record: logging.LogRecord) -> str:
    """The record's message with its arguments."""
    try:
        return record.getMessage()
    except (TypeError, ValueError):  # bad arguments: logging reports those itself
        return str(record.msg)


def _interval(text: str) -> float:
    """A finite number of seconds >= 0, for argparse."""
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not 0.0 <= value <= 86_400.0:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds in 0..86400")
    return value


def add_repeat_option(parser: argparse.ArgumentParser) -> None:
    """The --log-repeat-interval option of the long-running commands."""
    parser.add_argument(
        "--log-repeat-interval",
        type=_interval,
        default=DEFAULT_INTERVAL,
        metavar="S",
        help="log a repeated line at most once per S seconds, "
        f"with a count of the dropped ones (0: every line; {DEFAULT_INTERVAL:g})",
    )


def configure_logging(level: int | str, fmt: str, interval: float = DEFAULT_INTERVAL) -> RepeatFilter:
    """logging.basicConfig with one stream handler of ours that drops repeats.

    Only our own handler gets the filter: when the root logger already has handlers
    (someone else configured logging, pytest for one) basicConfig changes nothing.
    """
    repeat = RepeatFilter(interval)
    handler = logging.StreamHandler()
    handler.addFilter(repeat)
    logging.basicConfig(level=level, format=fmt, handlers=[handler])
    return repeat
