"""Checkpoints on a real file system: refused files, save errors, the background writer,
temp files left by a killed save.

A slow disk is an injected fsync (the red team's fault: fsync delayed 300-700 ms) that
waits on an event: tests wait on events, never on a fixed sleep.
"""

from __future__ import annotations

import contextlib
import errno
import json
import logging
import os
import re
import signal
import subprocess
import sys
import threading
from collections import Counter
from pathlib import Path

import pytest

import smlc_rover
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


@pytest.mark.parametrize(
    "content, reason",
    [
        (
            f'{{"format": 1, "fingerprint": "{FINGERPRINT}", "states": {"[" * 100_000}'.encode(),
            "nested too deeply",
        ),
        (b"\x80\xff\x00binary", "not UTF-8 text"),
    ],
    ids=["deeply nested", "binary"],
)
def test_a_file_that_cannot_be_a_checkpoint_is_refused_naming_it(tmp_path, caplog, content, reason):
    path = tmp_path / "learned.json"
    path.write_bytes(content)
    with pytest.raises(CheckpointError, match=rf"^checkpoint {re.escape(str(path))}: {reason}"):
        load_checkpoint(path, FINGERPRINT)
    assert reason in refused_warm_start(path, caplog)


def test_a_fifo_at_the_checkpoint_path_is_refused_without_blocking(tmp_path, caplog):
    path = tmp_path / "learned.json"
    os.mkfifo(path)
    try:
        assert "not a regular file" in refused_warm_start(path, caplog)
    finally:  # a reader blocked in open() (the bug) is let go by a writer; none: ENXIO
        with contextlib.suppress(OSError):
            os.close(os.open(path, os.O_WRONLY | os.O_NONBLOCK))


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


# ---- the background writer -------------------------------------------------------------


class SlowDisk:
    """An fsync held until `release` is set (the SD card's 300-700 ms, for as long as a test
    needs); it counts the writes that reach it and the most of them in progress at once."""

    def __init__(self) -> None:
        self.release = threading.Event()
        self.reached = threading.Semaphore(0)
        self.calls = 0
        self.in_progress = 0
        self.most_in_progress = 0
        self._lock = threading.Lock()

    def __call__(self, fd: int) -> None:
        with self._lock:
            self.calls += 1
            self.in_progress += 1
            self.most_in_progress = max(self.most_in_progress, self.in_progress)
        self.reached.release()
        self.release.wait(WAIT)
        os.fsync(fd)
        with self._lock:
            self.in_progress -= 1


class SnapshotPID(PID):
    """A PID whose every state snapshot is counted: a test can wait until one is taken."""

    def __init__(self, integral: float) -> None:
        super().__init__(PIDConfig(), 1.0)
        self.integral = integral
        self.snapshots = threading.Semaphore(0)

    def state_dict(self) -> dict[str, float]:
        self.snapshots.release()
        return super().state_dict()


def test_a_background_save_returns_during_the_write_and_the_latest_snapshot_is_written(tmp_path):
    path, disk, regimes, counters = tmp_path / "learned.json", SlowDisk(), controllers(1.0), Counter[str]()
    checkpointer = Checkpointer(path, FINGERPRINT, regimes, counters, fsync=disk)
    checkpointer.save_in_background()
    assert disk.reached.acquire(timeout=WAIT)  # the first write is held in fsync
    for integral in (2.0, 3.0):
        regimes["follow"].integral = integral
        checkpointer.save_in_background()
    assert disk.in_progress == 1 and not path.exists()  # returned with the write in progress
    regimes["follow"].integral = 4.0  # the live controller: the writer must not read it
    disk.release.set()
    assert checkpointer.flush(WAIT)
    assert saved_integral(path) == 3.0  # the latest snapshot; 2.0 was superseded, not queued
    assert disk.calls == 2 and disk.most_in_progress == 1  # never two writes at once
    assert counters["checkpoints"] == 2 and counters["checkpoint_errors"] == 0


def test_the_save_at_stop_waits_for_the_write_in_progress_then_writes_the_final_state(tmp_path):
    path, disk, follow = tmp_path / "learned.json", SlowDisk(), SnapshotPID(1.0)
    checkpointer = Checkpointer(path, FINGERPRINT, {**controllers(), "follow": follow}, Counter(), fsync=disk)
    checkpointer.save_in_background()
    assert follow.snapshots.acquire(timeout=WAIT) and disk.reached.acquire(timeout=WAIT)
    follow.integral = 2.0
    returned: list[bool] = []

    def save_at_stop() -> None:
        checkpointer.save()
        returned.append(disk.release.is_set())  # whether the first write had been let go

    stop = threading.Thread(target=save_at_stop)
    stop.start()
    assert follow.snapshots.acquire(timeout=WAIT)  # save() took the final state
    disk.release.set()
    stop.join(WAIT)
    assert returned == [True] and saved_integral(path) == 2.0
    assert disk.calls == 2 and disk.most_in_progress == 1


def test_the_save_at_stop_gives_up_on_a_hung_disk_after_its_timeout(tmp_path, caplog):
    path, disk = tmp_path / "learned.json", SlowDisk()
    checkpointer = Checkpointer(path, FINGERPRINT, controllers(1.0), Counter(), fsync=disk)
    with caplog.at_level(logging.ERROR, logger="smlc_rover.service"):
        checkpointer.save(timeout=0.05)
    assert caplog.messages == [
        f"checkpoint to {path} not written within 0.05 s (the disk is slow or hung): going on without it"
    ]
    disk.release.set()  # the disk comes back: the write handed over still completes
    assert checkpointer.flush(WAIT) and saved_integral(path) == 1.0


def test_writer_errors_are_logged_and_counted_and_the_writer_goes_on(tmp_path, caplog):
    path, counters = tmp_path / "learned.json", Counter[str]()
    failures: list[Exception] = [OSError(errno.EIO, os.strerror(errno.EIO)), RuntimeError("a bug")]

    def failing_fsync(fd: int) -> None:
        if failures:
            raise failures.pop(0)
        os.fsync(fd)

    checkpointer = Checkpointer(path, FINGERPRINT, controllers(1.0), counters, fsync=failing_fsync)
    with caplog.at_level(logging.ERROR, logger="smlc_rover.service"):
        for _ in range(3):
            checkpointer.save()
    assert caplog.messages == [
        f"checkpoint to {path} failed: Input/output error",
        f"checkpoint to {path} failed",  # with the bug's traceback
    ]
    assert caplog.records[1].exc_info is not None
    assert counters["checkpoint_errors"] == 2 and counters["checkpoints"] == 1
    assert os.listdir(tmp_path) == ["learned.json"] and saved_integral(path) == 1.0


# ---- temp files left by a killed save --------------------------------------------------

KILLED_SAVE = """
import os, signal, sys
from smlc_rover.service.checkpoint import save_checkpoint
save_checkpoint(sys.argv[1], "fp", {}, fsync=lambda fd: os.kill(os.getpid(), signal.SIGKILL))
"""


def test_temp_files_of_a_killed_save_are_removed_at_start_and_nothing_else(tmp_path, caplog):
    path = tmp_path / "learned.json"
    root = str(Path(smlc_rover.__file__).parents[1])
    killed = subprocess.run(
        [sys.executable, "-c", KILLED_SAVE, str(path)], env={**os.environ, "PYTHONPATH": root}, timeout=60
    )
    assert killed.returncode == -signal.SIGKILL
    (left,) = os.listdir(tmp_path)  # the temp file save_checkpoint was writing
    assert left.startswith(".learned.json.")
    (tmp_path / ".learned.json.a1_b2c3d").write_text("{}")  # another save, killed earlier
    path.write_text("{}")
    kept = [
        ".learned.json.abc",
        ".learned.json.abcdefgh.bak",
        ".learned.json.ABCDEFGH",
        ".other.json.abcdefgh",
    ]
    for name in kept:
        (tmp_path / name).write_text("{}")
    (tmp_path / ".learned.json.zzzzzzzz").mkdir()  # the pattern, but not a file
    os.symlink(path, tmp_path / ".learned.json.symlink")
    with caplog.at_level(logging.INFO, logger="smlc_rover.service"):
        Checkpointer(path, FINGERPRINT, controllers(), Counter())
    assert caplog.messages == [f"removed 2 temporary files of checkpoint {path} left by killed saves"]
    assert sorted(os.listdir(tmp_path)) == sorted(
        ["learned.json", *kept, ".learned.json.zzzzzzzz", ".learned.json.symlink"]
    )
