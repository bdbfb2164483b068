"""sd_notify: datagrams on a unix socket the test owns, watchdog timing, and silent no-ops."""

from __future__ import annotations

import logging
import os
import socket
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from smlc_rover.service.sdnotify import SdNotifier, watchdog_interval


@pytest.fixture
def notify_socket(tmp_path: Path) -> Iterator[tuple[socket.socket, str]]:
    """A bound unix datagram socket standing in for systemd's, and its path."""
    path = str(tmp_path / "notify")
    server = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    server.bind(path)
    server.settimeout(2.0)
    yield server, path
    server.close()


def received(server: socket.socket) -> list[str]:
    """The lines of the next datagram."""
    return server.recv(4096).decode().split("\n")


def test_ready_watchdog_stopping_status_datagrams(notify_socket):
    server, path = notify_socket
    notifier = SdNotifier({"NOTIFY_SOCKET": path})
    assert notifier.enabled
    assert notifier.ready("link up with system 1")
    assert received(server) == ["READY=1", "STATUS=link up with system 1"]
    assert notifier.watchdog()
    assert received(server) == ["WATCHDOG=1"]
    assert notifier.status("FAILSAFE:\nstate stale")
    assert received(server) == ["STATUS=FAILSAFE: state stale"]
    assert notifier.stopping()
    assert received(server) == ["STOPPING=1"]
    notifier.close()


def test_abstract_socket_address():
    name = f"smlc-test-{uuid.uuid4().hex}"
    server = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    server.bind("\0" + name)
    server.settimeout(2.0)
    try:
        notifier = SdNotifier({"NOTIFY_SOCKET": "@" + name})
        assert notifier.ready()
        assert received(server) == ["READY=1"]
        notifier.close()
    finally:
        server.close()


def test_no_notify_socket_is_a_silent_noop(caplog):
    notifier = SdNotifier({})
    with caplog.at_level(logging.DEBUG):
        assert not notifier.enabled
        assert notifier.ready() is False
        assert notifier.watchdog() is False
        assert notifier.stopping() is False
        assert notifier.watchdog_if_due(0.0) is False
    assert caplog.text == ""
    assert notifier.interval is None


def test_send_failure_is_logged_once_and_never_raised(tmp_path: Path, caplog):
    notifier = SdNotifier({"NOTIFY_SOCKET": str(tmp_path / "nobody-listens")})
    with caplog.at_level(logging.WARNING, logger="smlc_rover.service.sdnotify"):
        assert notifier.ready() is False
        assert notifier.watchdog() is False
        assert notifier.stopping() is False
    assert len(caplog.records) == 1
    assert "nobody-listens" in caplog.text


def test_watchdog_interval_is_half_of_watchdog_usec():
    assert watchdog_interval({"WATCHDOG_USEC": "2000000"}) == 1.0
    assert watchdog_interval({"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": str(os.getpid())}) == 1.0
    assert watchdog_interval({"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": "1"}) is None
    assert watchdog_interval({}) is None


@pytest.mark.parametrize("raw", ["0", "-5", "soon", ""])
def test_bad_watchdog_usec_is_ignored_with_a_warning(raw, caplog):
    with caplog.at_level(logging.WARNING, logger="smlc_rover.service.sdnotify"):
        assert watchdog_interval({"WATCHDOG_USEC": raw}) is None
    assert "WATCHDOG_USEC" in caplog.text


def test_watchdog_if_due_paces_pings_by_the_interval(notify_socket):
    server, path = notify_socket
    notifier = SdNotifier({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "250000"})
    assert notifier.interval == 0.125
    sent = [notifier.watchdog_if_due(t / 64) for t in range(0, 28)]  # exact binary fractions
    assert [i for i, ok in enumerate(sent) if ok] == [0, 8, 16, 24]
    assert [received(server) for _ in range(4)] == [["WATCHDOG=1"]] * 4
    notifier.close()


def test_watchdog_if_due_is_off_without_watchdog_usec(notify_socket):
    server, path = notify_socket
    notifier = SdNotifier({"NOTIFY_SOCKET": path})
    assert notifier.interval is None
    assert notifier.watchdog_if_due(100.0) is False
    server.settimeout(0.05)
    with pytest.raises(TimeoutError):
        server.recv(4096)
