"""Fixtures of the MAVLink tests: loopback UDP links and pymavlink peers playing the vehicle."""

from __future__ import annotations

import time
from collections.abc import Callable, Collection, Iterator
from dataclasses import replace
from typing import Any

import pytest
from mavlink_helpers import LEAD, VEHICLE, Peer, mavlink, poll_until
from signing_helpers import wall_clock  # noqa: F401  (a fixture)

from smlc_rover.mavlink import MavlinkSettings, VehicleLink
from smlc_rover.mavlink.messages import SAMPLE_KINDS


@pytest.fixture
def make_link() -> Iterator[Callable[..., tuple[VehicleLink, int]]]:
    """Open VehicleLinks on free loopback udpin ports: make_link(reads=..., clock=...,
    **settings) -> (link, port); by default they read every kind of sample, on the
    monotonic clock."""
    links: list[VehicleLink] = []

    def make(
        reads: Collection[type] = SAMPLE_KINDS, clock: Callable[[], float] = time.monotonic, **overrides: Any
    ) -> tuple[VehicleLink, int]:
        settings = replace(
            MavlinkSettings(endpoint="udpin:127.0.0.1:0", vehicle_system=VEHICLE, lead_system=LEAD),
            **overrides,
        )
        link = VehicleLink.open(settings, clock=clock, reads=reads)
        links.append(link)
        address = link.local_address
        assert address is not None, "a udpin link reports the port it bound"
        return link, address[1]

    yield make
    for link in links:
        link.close()


@pytest.fixture
def make_peer() -> Iterator[Callable[..., Peer]]:
    """Plain pymavlink peers: make_peer(port, system, component=1)."""
    peers: list[Peer] = []

    def make(port: int, system: int, component: int = 1) -> Peer:
        peer = Peer(port, system, component)
        peers.append(peer)
        return peer

    yield make
    for peer in peers:
        peer.close()


@pytest.fixture
def connected(
    make_link: Callable[..., tuple[VehicleLink, int]], make_peer: Callable[..., Peer]
) -> Callable[..., tuple[VehicleLink, Peer]]:
    """A link and a vehicle peer that has said hello (so the link knows where to send)."""

    def make(**overrides: Any) -> tuple[VehicleLink, Peer]:
        link, port = make_link(**overrides)
        vehicle = make_peer(port, VEHICLE)
        vehicle.send(
            vehicle.mav.heartbeat_encode(
                mavlink.MAV_TYPE_GROUND_ROVER,
                mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                0,
                mavlink.MAV_STATE_STANDBY,
            )
        )
        poll_until(link, lambda events: bool(events))
        return link, vehicle

    return make


@pytest.fixture
def decode() -> Callable[..., Any]:
    """Round-trip a message through MAVLink 2 bytes so it carries a header: decode(msg, system)."""

    def run(msg: Any, system: int = VEHICLE, component: int = 1) -> Any:
        mav = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
        return mav.decode(bytearray(msg.pack(mav)))

    return run
