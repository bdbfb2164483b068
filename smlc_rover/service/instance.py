"""One service per vehicle: an exclusive lock file in the state directory that names its holder.

`smlc-rover run` takes an flock on `{lock_dir}/smlc-rover-{vehicle_id}.lock` before it
opens the MAVLink link, and writes its pid and endpoint into it; a second service for the
same vehicle refuses to start with a message naming the first. The kernel drops the lock
when the process ends (even on SIGKILL), so a stale file never blocks a restart. The
exclusive bind of the link (smlc_rover.mavlink.udp) covers a second service for another
vehicle id on the same port; its error names the holder from the lock files here. A
checkpoint file has a lock of its own beside it (`.{name}.lock`): two vehicles configured
with one checkpoint path would overwrite each other's learned state.
"""

from __future__ import annotations

import fcntl
import logging
import os
from pathlib import Path

LOCK_PATTERN = "smlc-rover-*.lock"
log = logging.getLogger(__name__)


class InstanceError(RuntimeError):
    """Another service already runs for this vehicle (or the lock cannot be taken)."""


def lock_directory(lock_dir: str | None, checkpoint_path: str | None) -> Path | None:
    """Where the lock lives: lock_dir, else the checkpoint's directory (the state directory);
    None without either, or if it does not exist (a warning: then only the exclusive bind
    keeps a second service out; a missing state directory must not stop the controller)."""
    if lock_dir is not None:
        path = Path(lock_dir)
    elif checkpoint_path is not None:
        path = Path(checkpoint_path).parent
    else:
        return None
    if not path.is_dir():
        log.warning(
            "lock directory %s does not exist: no lock file, only the exclusive bind "
            "keeps a second service out",
            path,
        )
        return None
    return path


class InstanceLock:
    """The held lock of this process; `release` (or process exit) frees it."""

    def __init__(self, path: Path, claim: str, endpoint: str) -> None:
        """Take the lock file `path` or raise InstanceError: `claim` (what its holder does)
        and who holds it."""
        self.path = path
        try:
            self._fd: int | None = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise InstanceError(f"lock file {self.path}: {exc.strerror}") from None
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read(self.path) or "another process"
            os.close(self._fd)
            self._fd = None
            raise InstanceError(f"{claim} by {holder} (lock {self.path}); stop it first") from None
        self.record(endpoint)

    @classmethod
    def for_vehicle(cls, directory: Path, vehicle_id: str, endpoint: str) -> InstanceLock:
        """The lock of vehicle `vehicle_id` in the state directory."""
        path = directory / f"smlc-rover-{vehicle_id}.lock"
        return cls(path, f"vehicle {vehicle_id!r} is already controlled", endpoint)

    @classmethod
    def for_checkpoint(cls, checkpoint: str | Path, endpoint: str) -> InstanceLock:
        """The lock of a checkpoint file, beside it."""
        checkpoint = Path(checkpoint)
        path = checkpoint.parent / f".{checkpoint.name}.lock"
        return cls(path, f"checkpoint {checkpoint} is already written", endpoint)

    def record(self, endpoint: str) -> None:
        """Name this process and its endpoint (as bound: port 0 becomes the OS's pick) in the file."""
        if self._fd is not None:
            os.ftruncate(self._fd, 0)
            os.pwrite(self._fd, f"smlc-rover pid {os.getpid()} on {endpoint}\n".encode(), 0)

    def release(self) -> None:
        """Unlock and close (the file stays: the next holder overwrites it)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def holder_of(directory: Path, endpoint: str) -> str | None:
    """The running service whose lock file names `endpoint`, if any."""
    for path in sorted(directory.glob(LOCK_PATTERN)):
        text = _read(path)
        if text and text.endswith(f" on {endpoint}") and _locked(path):
            return text
    return None


def port_holder(port: int) -> str | None:
    """The process holding UDP `port` on this machine, from /proc (Linux; None elsewhere or
    if it is not ours to see): e.g. "pid 4242 (smlc-rover run --config rover.toml)"."""
    inodes = set()
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for fields in (line.split() for line in lines):
            if len(fields) > 9 and int(fields[1].rsplit(":", 1)[1], 16) == port:
                inodes.add(f"socket:[{fields[9]}]")
    for fd_dir in Path("/proc").glob("[0-9]*/fd") if inodes else ():
        try:
            if any(os.readlink(fd) in inodes for fd in fd_dir.iterdir()):
                cmdline = (fd_dir.parent / "cmdline").read_bytes().replace(b"\0", b" ")
                return f"pid {fd_dir.parent.name} ({' '.join(cmdline.decode(errors='replace').split())})"
        except OSError:
            continue
    return None


def _read(path: Path) -> str:
    """A lock file's one line (empty if unreadable)."""
    try:
        return path.read_text(errors="replace").strip()
    except OSError:
        return ""


def _locked(path: Path) -> bool:
    """Whether a live process holds the lock on `path`."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
    return False
