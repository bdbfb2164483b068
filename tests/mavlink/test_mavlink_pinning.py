"""Peer pins: a lead routed by the autopilot stays pinned while the autopilot is heard."""

from smlc_rover.mavlink.pinning import PeerPins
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
