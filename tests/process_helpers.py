"""A command-line program of the project in a subprocess, one output stream read line by line."""

from __future__ import annotations

import queue
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path


class Cli:
    """`python -m MODULE ARGS` in a subprocess (smlc_rover.cli by default); the `watch`
    stream ("stdout" or "stderr", where logs go) is read line by line in the background."""

    def __init__(
        self,
        *args: str | Path,
        module: str = "smlc_rover.cli",
        watch: str = "stdout",
        env: Mapping[str, str] | None = None,
    ) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", module, *map(str, args)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=None if env is None else dict(env),
        )
        self._watched = self.proc.stdout if watch == "stdout" else self.proc.stderr
        self._other = self.proc.stderr if watch == "stdout" else self.proc.stdout
        self.lines: list[str] = []
        self._queue: queue.Queue[str] = queue.Queue()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self._watched is not None
        for line in self._watched:
            self._queue.put(line.rstrip("\n"))

    def wait_line(self, predicate: Callable[[str], bool], timeout: float) -> str:
        """The first new watched line for which `predicate` holds; AssertionError after `timeout`."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                line = self._queue.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                raise AssertionError(
                    f"no such line within {timeout} s; got {self.lines}; other stream: {self.other_so_far()}"
                ) from None
            self.lines.append(line)
            if predicate(line):
                return line

    def other_so_far(self) -> str:
        """The unwatched stream, if the process has exited (reading it earlier would block)."""
        if self.proc.poll() is None or self._other is None:
            return "(still running)"
        return self._other.read()

    def finish(self, timeout: float) -> tuple[int, list[str], str]:
        """Wait for exit; return the status, every watched line and the other stream."""
        self.proc.wait(timeout)
        self._reader.join(timeout)
        while not self._queue.empty():
            self.lines.append(self._queue.get())
        other = self._other.read() if self._other else ""
        return self.proc.returncode, self.lines, other

    def __enter__(self) -> Cli:
        return self

    def __exit__(self, *_exc: object) -> None:
        """End the process if it still runs (test clean-up)."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5)
