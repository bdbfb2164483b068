"""A dependency-free sd_notify client: READY, WATCHDOG, STOPPING and STATUS datagrams to systemd.

The protocol is one datagram of `KEY=value` lines to the unix socket named by
$NOTIFY_SOCKET (a path, or `@name` for an abstract socket). Without the variable
(not run by systemd, or Type is not notify) every call is a no-op. The socket
is non-blocking and a failed send is logged once and never raised: the control
loop must not stop because the service manager is unreachable.
"""

from __future__ import annotations

import logging
import os
import socket
from collections.abc import Mapping

log = logging.getLogger(__name__)


def _address(value: str) -> str | bytes:
    """The socket address for $NOTIFY_SOCKET: `@` marks Linux's abstract namespace."""
    return b"\0" + value[1:].encode() if value.startswith("@") else value


def watchdog_interval(environ: Mapping[str, str] | None = None) -> float | None:
    """Seconds between WATCHDOG=1 pings (half of $WATCHDOG_USEC), or None if not requested of us.

    None when WATCHDOG_USEC is unset, not a positive integer, or WATCHDOG_PID names
    another process (the watchdog then belongs to it, as sd_watchdog_enabled says).
    """
    env = os.environ if environ is None else environ
    raw = env.get("WATCHDOG_USEC")
    if raw is None:
        return None
    pid = env.get("WATCHDOG_PID")
    if pid is not None and pid.strip() != str(os.getpid()):
        return None
    try:
        usec = int(raw)
    except ValueError:
        usec = 0
    if usec <= 0:
        log.warning("ignoring WATCHDOG_USEC=%r: expected a positive integer of microseconds", raw)
        return None
    return usec / 2e6


class SdNotifier:
    """Sends sd_notify messages to $NOTIFY_SOCKET; every method is a no-op when it is unset."""

    def __init__(self, environ: Mapping[str, str] | None = None) -> None:
        """Read NOTIFY_SOCKET and the watchdog settings from `environ` (default os.environ)."""
        env = os.environ if environ is None else environ
        target = env.get("NOTIFY_SOCKET", "")
        self.enabled = bool(target)
        self.interval = watchdog_interval(env) if self.enabled else None
        self._address = _address(target) if self.enabled else ""
        self._target = target
        self._socket: socket.socket | None = None
        self._warned = False
        self._last_watchdog: float | None = None

    def notify(self, *lines: str) -> bool:
        """Send `lines` (e.g. "READY=1") as one datagram; True if it was sent."""
        if not self.enabled:
            return False
        try:
            if self._socket is None:
                self._socket = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
                self._socket.setblocking(False)
            self._socket.sendto("\n".join(lines).encode(), self._address)
        except OSError as exc:
            if not self._warned:
                self._warned = True
                log.warning(
                    "sd_notify to NOTIFY_SOCKET=%r failed (further failures are silent): %s",
                    self._target,
                    exc,
                )
            return False
        return True

    def ready(self, status: str | None = None) -> bool:
        """READY=1: startup is finished (for the service, the vehicle link is up)."""
        return self.notify("READY=1", *self._status_line(status))

    def stopping(self, status: str | None = None) -> bool:
        """STOPPING=1: shutdown has begun."""
        return self.notify("STOPPING=1", *self._status_line(status))

    def status(self, text: str) -> bool:
        """STATUS=text: a one-line state shown by `systemctl status`."""
        return self.notify(*self._status_line(text))

    def watchdog(self) -> bool:
        """WATCHDOG=1: the loop is alive (systemd restarts the unit if these stop)."""
        return self.notify("WATCHDOG=1")

    def watchdog_if_due(self, now: float) -> bool:
        """Send WATCHDOG=1 if the watchdog is on and `interval` s have passed since the last one.

        `now` is the caller's monotonic clock; call it every control period.
        """
        if self.interval is None:
            return False
        if self._last_watchdog is not None and now - self._last_watchdog < self.interval:
            return False
        self._last_watchdog = now
        return self.watchdog()

    @staticmethod
    def _status_line(text: str | None) -> tuple[str, ...]:
        """A STATUS= line for `text` (newlines would end the field, so they become spaces)."""
        if text is None:
            return ()
        return ("STATUS=" + " ".join(text.splitlines()),)

    def close(self) -> None:
        """Close the socket (further messages reopen it)."""
        if self._socket is not None:
            self._socket.close()
            self._socket = None
