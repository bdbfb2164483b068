"""Checkpoints on a real file system: refused files, save errors, the background writer,
temp files left by a killed save.

A slow disk is an injected fsync (the red team's fault: fsync delayed 300-700 ms) that
waits on an event: tests wait on events, never on a fixed sleep.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import threading
from collections import Counter
from pathlib import Path

import pytest

from smlc_rover.core.baselines import PID, PIDConfig
from smlc_rover.logs import RepeatFilter
from smlc_rover.service.checkpoint import Checkpointer, CheckpointError, load_checkpoint

FINGERPRINT = "fp"
WAIT = 10.0  # seconds an event may take on a loaded machine before the test fails


def controllers(integral: float = 0.0) -> dict[str, PID]:
    """Both regimes as PIDs, whose learned state is one number."""
    regimes = {"follow": PID(PIDConfig(), 1.0), "cruise": PID(PIDConfig(), 1.0)}
    for pid in regimes.values():
        pid.integral = integral
    return regimes


def saved_integral(path: Path) -> float:
    """The follow regime's integral in the checkpoint at `path`."""
    return json.loads(path.read_text())["states"]["follow"]["integral"]


# ---- refused at start ------------------------------------------------------------------


def refused_warm_start(path: Path, caplog: pytest.LogCaptureFixture) -> str:
    """Warm start from `path` (in a thread: a hang fails the test); the refusal logged."""
    regimes, counters = controllers(0.5), Counter[str]()
    checkpointer = Checkpointer(path, FINGERPRINT, regimes, counters)
    with caplog.at_level(logging.ERROR, logger="smlc_rover.service"):
        worker = threading.Thread(target=checkpointer.warm_start, daemon=True)
        worker.start()
        worker.join(WAIT)
    assert not worker.is_alive(), f"warm start from {path} still blocked after {WAIT} s"
    assert counters["checkpoint_refused"] == 1 and counters["warm_starts"] == 0
    assert all(pid.integral == 0.5 for pid in regimes.values())  # the configured state kept
    (message,) = [r.getMessage() for r in caplog.records if "warm start refused" in r.getMessage()]
    assert str(path) in message
    return message


def test_a_deeply_nested_checkpoint_is_refused_naming_the_file(tmp_path, caplog):
    path = tmp_path / "learned.json"
    path.write_text(f'{{"format": 1, "fingerprint": "{FINGERPRINT}", "states": {"[" * 100_000}')
    with pytest.raises(CheckpointError, match=rf"^checkpoint {path}: nested too deeply"):
        load_checkpoint(path, FINGERPRINT)
    assert "nested too deeply" in refused_warm_start(path, caplog)


def test_a_fifo_at_the_checkpoint_path_is_refused_without_blocking(tmp_path, caplog):
    path = tmp_path / "learned.json"
    os.mkfifo(path)
    try:
        assert "not a regular file" in refused_warm_start(path, caplog)
    finally:  # a reader blocked in open() (the bug) is let go by a writer; none: ENXIO
        with contextlib.suppress(OSError):
            os.close(os.open(path, os.O_WRONLY | os.O_NONBLOCK))


def test_a_binary_checkpoint_is_refused_naming_the_file(tmp_path, caplog):
    path = tmp_path / "learned.json"
    path.write_bytes(b"\x80\xff\x00binary")
    with pytest.raises(CheckpointError, match=rf"^checkpoint {path}: not UTF-8 text"):
        load_checkpoint(path, FINGERPRINT)
    assert "not UTF-8 text" in refused_warm_start(path, caplog)


# ---- save errors -----------------------------------------------------------------------


def test_a_failing_save_names_the_checkpoint_not_its_temp_file_so_repeats_collapse(tmp_path, caplog):
    path = tmp_path / "learned.json"
    path.mkdir()  # rename onto a directory fails, as root too (a read-only directory does not)
    counters = Counter[str]()
    checkpointer = Checkpointer(path, FINGERPRINT, controllers(), counters)
    with caplog.at_level(logging.ERROR, logger="smlc_rover.service"):
        checkpointer.save()
        checkpointer.save()
    assert counters["checkpoint_errors"] == 2 and counters["checkpoints"] == 0
    first, second = caplog.records
    assert first.getMessage() == f"checkpoint to {path} failed: Is a directory"
    repeats = RepeatFilter(clock=lambda: 0.0)
    assert repeats.filter(first) and not repeats.filter(second)  # one line per interval
    assert os.listdir(tmp_path) == ["learned.json"]  # the temp files removed
