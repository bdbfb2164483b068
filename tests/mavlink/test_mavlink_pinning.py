"""Peer pins: a lead routed by the autopilot stays pinned while the autopilot is heard; the
addresses the vehicle system spoke from are remembered within a bound."""

from smlc_rover.mavlink.pinning import PeerPins, RecentAddresses
from smlc_rover.mavlink.udp import PinnedUdp

AUTOPILOT = ("127.0.0.1", 45001)


def test_a_lead_behind_a_live_autopilot_is_never_released_and_both_go_when_both_are_silent():
    conn = PinnedUdp("127.0.0.1", 0, listen=True, source_system=255, source_component=191)
    try:
        pins = PeerPins(conn, "vehicle", {"vehicle": None, "lead": None}, peer_release_timeout=10.0)
        pins.pin("vehicle", AUTOPILOT, now=0.0)
        pins.pin("lead", AUTOPILOT, now=0.0)  # routed by the autopilot
        for t in range(1, 30):  # the lead falls silent; the autopilot keeps talking
            pins.heard("vehicle", float(t))
            assert pins.expire(float(t)) == []
        assert pins.addresses["lead"] == AUTOPILOT and not conn.open  # no stranger is read
        assert sorted(pins.expire(29.0 + 10.5)) == ["lead", "vehicle"]  # both silent now
        assert conn.open
    finally:
        conn.close()


def test_a_peer_is_released_the_first_time_it_has_been_silent_too_long():
    """expire answers most calls without looking at every peer: never at the cost of a late
    release, whether the peer was heard again or expire was asked in between."""
    conn = PinnedUdp("127.0.0.1", 0, listen=True, source_system=1, source_component=1)
    try:
        pins = PeerPins(conn, "gcs", {"gcs": None}, peer_release_timeout=10.0)
        pins.pin("gcs", AUTOPILOT, now=0.0)
        assert pins.expire(5.0) == []
        pins.heard("gcs", 7.0)
        assert pins.expire(10.5) == [] and pins.expire(17.0) == []  # heard at 7: 10 s is not more
        assert pins.expire(17.25) == ["gcs"] and conn.open
        pins.pin("gcs", AUTOPILOT, now=20.0)
        assert pins.expire(30.0) == []
        assert pins.expire(30.5) == ["gcs"]
    finally:
        conn.close()


def test_peers_are_never_released_with_timeout_zero():
    conn = PinnedUdp("127.0.0.1", 0, listen=True, source_system=1, source_component=1)
    try:
        pins = PeerPins(conn, "gcs", {"gcs": None}, peer_release_timeout=0.0)
        pins.pin("gcs", AUTOPILOT, now=0.0)
        assert pins.expire(1e9) == [] and not conn.open
    finally:
        conn.close()


def test_recent_addresses_keep_the_newest_noted_and_never_grow_past_their_size():
    """A flood of vehicle-system senders from many ports cannot grow the link's memory."""
    recent = RecentAddresses(2)
    first, second, third = AUTOPILOT, ("127.0.0.1", 45002), ("127.0.0.1", 45003)
    recent.note(first)
    recent.note(second)
    recent.note(first)  # noted again: the newest
    recent.note(third)
    assert first in recent and third in recent and second not in recent
