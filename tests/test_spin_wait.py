"""spin_wait: a bounded poll before select(), on real loopback sockets."""

from __future__ import annotations

import os
import socket
import threading
import time

import pytest

from smlc_rover.spin_wait import select_readable, usable_spin


@pytest.fixture
def pair():
    """A bound receiver and a sender on loopback."""
    with (
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx,
    ):
        rx.bind(("127.0.0.1", 0))
        yield rx, tx


@pytest.mark.parametrize("spin", [0.0, 0.05])
def test_ready_data_is_seen_at_once(pair, spin):
    rx, tx = pair
    tx.sendto(b"x", rx.getsockname())
    assert select_readable([rx.fileno()], 1.0, spin) == [rx.fileno()]


@pytest.mark.parametrize("spin", [0.0, 0.002, 1.0])
def test_nothing_readable_returns_empty_after_the_timeout(pair, spin):
    rx, _ = pair
    start = time.monotonic()
    assert select_readable([rx.fileno()], 0.02, spin) == []
    assert time.monotonic() - start >= 0.02


@pytest.mark.parametrize("spin", [0.0, 0.001, 10.0])
def test_data_arriving_while_waiting_ends_the_wait(pair, spin):
    rx, tx = pair
    sent = threading.Event()

    def send_later() -> None:
        sent.wait()
        tx.sendto(b"x", rx.getsockname())

    sender = threading.Thread(target=send_later)
    sender.start()
    sent.set()
    assert select_readable([rx.fileno()], 30.0, spin) == [rx.fileno()]
    sender.join()


def test_spin_is_off_on_one_cpu():
    cpus = os.sched_getaffinity(0)
    assert usable_spin(0.0) == 0.0
    assert usable_spin(0.001) == (0.001 if len(cpus) > 1 else 0.0)
    try:
        os.sched_setaffinity(0, {min(cpus)})
        assert usable_spin(0.001) == 0.0
    finally:
        os.sched_setaffinity(0, cpus)


def test_the_service_spins_in_lockstep_only():
    from smlc_rover.service.config import load_service_config
    from smlc_rover.service.loop import input_spin

    spin = 0.0005 if len(os.sched_getaffinity(0)) > 1 else 0.0
    assert input_spin(load_service_config(None, [])) == 0.0
    assert input_spin(load_service_config(None, ["control.trigger='ego_position'"])) == 0.0
    assert input_spin(load_service_config(None, ["control.trigger='lockstep'"])) == spin
    assert (
        input_spin(load_service_config(None, ["control.trigger='lockstep'", "control.lockstep_spin_us=0"]))
        == 0
    )


def test_a_link_waiting_with_a_spin_returns_on_data(pair):
    from smlc_rover.mavlink import MavlinkSettings, VehicleLink

    with VehicleLink.open(MavlinkSettings(endpoint="udpin:127.0.0.1:0")) as link:
        _, tx = pair
        tx.sendto(b"x", link.local_address)
        start = time.monotonic()
        link.wait_readable(30.0, spin=0.001)
        assert time.monotonic() - start < 30.0
