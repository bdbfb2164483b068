"""Learned controller state on disk: written atomically, refused if from another config;
`Checkpointer` is the service's warm start and saves, written by a thread of their own."""

from __future__ import annotations

import json
import logging
import os
import re
import stat
import tempfile
import threading
from collections import Counter
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from smlc_rover.core.acc import Regime
from smlc_rover.core.controller import Controller

log = logging.getLogger("smlc_rover.service")

FORMAT = 1
SAVE_TIMEOUT = 3.0
"""Seconds the save at stop waits for the disk at most (the unit gives a stop 5 s)."""


class CheckpointError(ValueError):
    """A checkpoint cannot be used; the message says why."""


def save_checkpoint(
    path: str | Path, fingerprint: str, states: dict[str, Any], fsync: Callable[[int], None] = os.fsync
) -> None:
    """Write {format, fingerprint, states} to `path` atomically (temp file, fsync, rename);
    `fsync` is injectable, as a slow or failing disk."""
    path = Path(path)
    payload = json.dumps({"format": FORMAT, "fingerprint": fingerprint, "states": states})
    fd, tmp = tempfile.mkstemp(prefix=_temp_prefix(path), dir=path.parent or ".")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(payload)
            fh.flush()
            fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _temp_prefix(path: Path) -> str:
    """How the name of a temp file save_checkpoint writes for `path` begins."""
    return f".{path.name}."


def remove_stale_temp_files(path: str | Path) -> int:
    """Remove the temp files a killed save_checkpoint left beside `path` (regular files named as
    mkstemp names them: the prefix and 8 of a-z, 0-9, _), nothing else; how many it removed."""
    path = Path(path)
    stale = re.compile(re.escape(_temp_prefix(path)) + "[a-z0-9_]{8}")
    removed = 0
    with os.scandir(path.parent) as entries:
        for entry in entries:
            if stale.fullmatch(entry.name) and entry.is_file(follow_symlinks=False):
                os.unlink(entry.path)
                removed += 1
    return removed


def load_checkpoint(path: str | Path, fingerprint: str) -> dict[str, Any]:
    """The saved states, or CheckpointError (naming the file and why) if it is unreadable, not
    a checkpoint, or written under another config."""
    try:
        text = _read_regular_file(Path(path)).decode("utf-8")
        data = json.loads(text)
    except OSError as exc:
        raise CheckpointError(f"checkpoint {path}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise CheckpointError(f"checkpoint {path}: not UTF-8 text (byte {exc.start}: {exc.reason})") from None
    except json.JSONDecodeError as exc:
        raise CheckpointError(f"checkpoint {path}: not valid JSON ({exc})") from None
    except RecursionError:
        raise CheckpointError(f"checkpoint {path}: nested too deeply to be a checkpoint") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise CheckpointError(
            f"checkpoint {path}: unknown format {data.get('format')!r}"
            if isinstance(data, dict)
            else f"checkpoint {path}: not an object"
        )
    if data.get("fingerprint") != fingerprint:
        raise CheckpointError(
            f"checkpoint {path} was saved under a different controller configuration "
            f"(fingerprint {data.get('fingerprint')!r}, this config {fingerprint!r}); "
            "starting from the configured initial state"
        )
    states = data.get("states")
    if not isinstance(states, dict):
        raise CheckpointError(f"checkpoint {path}: no controller states")
    return states


def _read_regular_file(path: Path) -> bytes:
    """The file's bytes; CheckpointError if it is not a regular file (reading a FIFO blocks
    until a writer comes: the start would hang). Opened without blocking, then checked."""
    with open(os.open(path, os.O_RDONLY | os.O_NONBLOCK), "rb") as fh:
        if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
            raise CheckpointError(f"checkpoint {path}: not a regular file")
        return fh.read()


class Checkpointer:
    """The regimes' learned state and its file: warm start from it, save to it; what happens
    is counted in `counters` (warm_starts, checkpoint_refused, checkpoints, checkpoint_errors).

    Saves are written by one writer thread, which runs while there is a snapshot to write
    and gets plain data only (`states()`, taken by the caller), never the controllers.
    """

    def __init__(
        self,
        path: str | Path | None,
        fingerprint: str,
        controllers: Mapping[Regime, Controller],
        counters: Counter[str],
        fsync: Callable[[int], None] = os.fsync,
    ) -> None:
        self.path = path
        self.fingerprint = fingerprint
        self.controllers = controllers
        self.counters = counters
        self._fsync = fsync
        self._changed = threading.Condition()  # guards the two below
        self._latest: dict[str, Any] | None = None  # the snapshot still to write
        self._writer: threading.Thread | None = None
        if path is not None:
            self._remove_stale_temp_files(path)

    def _remove_stale_temp_files(self, path: str | Path) -> None:
        """At start: nothing else removes the temp files of saves killed mid-write (SIGKILL)."""
        try:
            removed = remove_stale_temp_files(path)
        except OSError as exc:
            log.warning("temporary files of checkpoint %s not removed: %s", path, exc.strerror or exc)
            return
        if removed:
            log.warning("removed %d temporary files of checkpoint %s left by killed saves", removed, path)

    def states(self) -> dict[str, Any]:
        """Every regime's learned state as plain data."""
        return {regime: c.state_dict() for regime, c in self.controllers.items()}

    def warm_start(self) -> None:
        """Resume the controllers from the file if there is one (refusing a foreign one)."""
        if self.path is None:
            return
        if not Path(self.path).exists():
            log.info("no checkpoint at %s yet: starting from the configured state", self.path)
            return
        backup = self.states()
        try:
            states = load_checkpoint(self.path, self.fingerprint)
            for regime, controller in self.controllers.items():
                controller.load_state_dict(states[regime])
        except (CheckpointError, KeyError, ValueError) as exc:
            for regime, controller in self.controllers.items():
                controller.load_state_dict(backup[regime])
            log.error("warm start refused: %s", exc)
            self.counters["checkpoint_refused"] += 1
            return
        log.info("warm start from %s", self.path)
        self.counters["warm_starts"] += 1

    def save_in_background(self) -> None:
        """Hand the learned state to the writer thread and return at once: the control loop
        must not wait on the disk (an SD card's fsync can take 700 ms). A snapshot not yet
        being written is replaced by the newer one, so nothing queues up."""
        if self.path is None:
            return
        states = self.states()
        with self._changed:
            self._latest = states
            if self._writer is None:
                self._writer = threading.Thread(
                    target=self._write_all, args=(self.path,), name="checkpoint-writer", daemon=True
                )
                self._writer.start()

    def flush(self, timeout: float) -> bool:
        """Wait at most `timeout` s for every snapshot handed over to be written: whether they were."""
        with self._changed:
            return self._changed.wait_for(lambda: self._writer is None, timeout)

    def save(self, timeout: float = SAVE_TIMEOUT) -> None:
        """Write the learned state and wait for it, the write in progress first (the save at
        stop), at most `timeout` s in all: a hung disk must not hold the stop for ever."""
        if self.path is None:
            return
        self.save_in_background()
        if not self.flush(timeout):
            log.error(
                "checkpoint to %s not written within %g s (the disk is slow or hung): going on without it",
                self.path,
                timeout,
            )

    def _write_all(self, path: str | Path) -> None:
        """The writer thread: write the latest snapshot until none is left, then end."""
        while True:
            with self._changed:
                states, self._latest = self._latest, None
                if states is None:
                    self._writer = None
                    self._changed.notify_all()
                    return
            self._write(path, states)

    def _write(self, path: str | Path, states: dict[str, Any]) -> None:
        """Save one snapshot, counted; failures are logged, not raised (the writer goes on)."""
        try:
            save_checkpoint(path, self.fingerprint, states, self._fsync)
            self.counters["checkpoints"] += 1
        except OSError as exc:  # strerror, not str(exc): that names the random temp file,
            # and the log's repeat filter would never see two failures as one kind
            log.error("checkpoint to %s failed: %s", path, exc.strerror or exc)
            self.counters["checkpoint_errors"] += 1
        except Exception:  # a bug, not the disk: its traceback, and the next save still runs
            log.exception("checkpoint to %s failed", path)
            self.counters["checkpoint_errors"] += 1
