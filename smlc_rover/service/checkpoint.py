"""Learned controller state on disk: written atomically, refused if from another config;
`Checkpointer` is the service's warm start and saves."""

from __future__ import annotations

import json
import logging
import os
import stat
import tempfile
from collections import Counter
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from smlc_rover.core.acc import Regime
from smlc_rover.core.controller import Controller

log = logging.getLogger("smlc_rover.service")

FORMAT = 1


class CheckpointError(ValueError):
    """A checkpoint cannot be used; the message says why."""


def save_checkpoint(path: str | Path, fingerprint: str, states: dict[str, Any]) -> None:
    """Write {format, fingerprint, states} to `path` atomically (temp file, fsync, rename)."""
    path = Path(path)
    payload = json.dumps({"format": FORMAT, "fingerprint": fingerprint, "states": states})
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent or ".")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(payload)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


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
    is counted in `counters` (warm_starts, checkpoint_refused, checkpoints, checkpoint_errors)."""

    def __init__(
        self,
        path: str | Path | None,
        fingerprint: str,
        controllers: Mapping[Regime, Controller],
        counters: Counter[str],
    ) -> None:
        self.path = path
        self.fingerprint = fingerprint
        self.controllers = controllers
        self.counters = counters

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

    def save(self) -> None:
        """Write the learned state (if a path is configured); failures are logged, not raised."""
        if self.path is None:
            return
        try:
            save_checkpoint(self.path, self.fingerprint, self.states())
            self.counters["checkpoints"] += 1
        except OSError as exc:  # strerror, not str(exc): that names the random temp file,
            # and the log's repeat filter would never see two failures as one kind
            log.error("checkpoint to %s failed: %s", self.path, exc.strerror or exc)
            self.counters["checkpoint_errors"] += 1
