"""Learned controller state on disk: written atomically, refused if from another config."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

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
    """The saved states, or CheckpointError if unreadable or written under another config."""
    try:
        data = json.loads(Path(path).read_text())
    except OSError as exc:
        raise CheckpointError(f"checkpoint {path}: {exc.strerror}") from None
    except json.JSONDecodeError as exc:
        raise CheckpointError(f"checkpoint {path}: not valid JSON ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint {path}: unknown format {data.get('format')!r}"
                              if isinstance(data, dict) else f"checkpoint {path}: not an object")
    if data.get("fingerprint") != fingerprint:
        raise CheckpointError(
            f"checkpoint {path} was saved under a different controller configuration "
            f"(fingerprint {data.get('fingerprint')!r}, this config {fingerprint!r}); "
            "starting from the configured initial state")
    states = data.get("states")
    if not isinstance(states, dict):
        raise CheckpointError(f"checkpoint {path}: no controller states")
    return states
