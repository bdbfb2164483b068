"""Output files checked before a run starts, so a bad --plot/--csv/--out path is a message
at once, not a traceback after the run."""

from __future__ import annotations

import os
from pathlib import Path

from smlc_rover.settings import ConfigError


def require_writable(path: str | None, option: str) -> None:
    """ConfigError naming `option` unless `path` can be created (its directory exists and is
    writable, and it is not itself a directory); None is no output."""
    if path is None:
        return
    target = Path(path)
    parent = target.parent if str(target.parent) else Path(".")
    if target.is_dir():
        raise ConfigError(f"{option} {path}: is a directory, not a file")
    if not parent.is_dir():
        raise ConfigError(f"{option} {path}: directory {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK) or (target.exists() and not os.access(target, os.W_OK)):
        raise ConfigError(f"{option} {path}: not writable")
