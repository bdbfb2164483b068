"""Issue 12, logs that cannot flood: 2000 badly signed frames make two "sig mismatch" lines."""

from __future__ import annotations

import io
import logging

from mavlink_helpers import Peer
from service_helpers import wait_for

from smlc_rover.logs import RepeatFilter
from smlc_rover.mavlink import MavlinkSettings, VehicleLink

FRAMES = 2000
BATCH = 100  # sent, then drained (the socket buffer holds a few hundred)


def test_a_signing_flood_logs_one_line_and_a_count(tmp_path):
    key = tmp_path / "link.key"
    key.write_text(bytes(range(32)).hex())
    stream = io.StringIO()
    handler = logging.StreamHandler(stream)
    now = [0.0]
    handler.addFilter(RepeatFilter(10.0, clock=lambda: now[0]))
    root = logging.getLogger()
    level = root.level
    root.addHandler(handler)
    root.setLevel(logging.INFO)
    link = VehicleLink.open(MavlinkSettings(endpoint="udpin:127.0.0.1:0", signing_key_file=str(key)))
    forger = Peer(link.local_address[1], 1)
    forger.conn.setup_signing(bytes(32), sign_outgoing=True)  # the wrong key
    try:
        for batch in range(FRAMES // BATCH):
            for _ in range(BATCH):
                forger.send(forger.mav.heartbeat_encode(10, 3, 0, 0, 4))
            assert wait_for(  # each frame rejected, or dropped unread beyond the strangers' budget
                lambda n=(batch + 1) * BATCH: (
                    link.poll() == [] and link.counters.signing_rejected + link.counters.strangers >= n
                ),
                5.0,
            )
            if batch == FRAMES // BATCH // 2:
                now[0] = 11.0  # the interval has passed: the next line carries the count
    finally:
        root.removeHandler(handler)
        root.setLevel(level)
        link.close()
        forger.close()
    lines = [line for line in stream.getvalue().splitlines() if "sig mismatch" in line]
    assert len(lines) == 2, lines[:5]
    assert "more like this" in lines[1]


def test_distinct_lines_pass_and_lines_differing_only_in_numbers_are_one_kind():
    repeat = RepeatFilter(10.0, clock=lambda: 0.0)

    def passes(msg: str, *args: object) -> bool:
        return repeat.filter(
            logging.LogRecord("smlc_rover.service", logging.WARNING, "loop", 1, msg, args, None)
        )

    assert passes("%s -> %s: %s", "WAITING", "STANDBY", "vehicle disarmed")
    assert passes("%s -> %s: %s", "STANDBY", "ACTIVE", "state fresh and valid")
    assert passes("%s -> %s: %s", "ACTIVE", "FAILSAFE", "state stale for 0.21 s")
    assert not passes("%s -> %s: %s", "ACTIVE", "FAILSAFE", "state stale for 0.23 s")


def record(msg: str, *args: object, **extra: object) -> logging.LogRecord:
    """A service log record, with `extra` attributes as logging's extra= sets them."""
    rec = logging.LogRecord("smlc_rover.service", logging.INFO, "loop", 1, msg, args, None)
    rec.__dict__.update(extra)
    return rec


def test_a_record_may_name_its_kind_so_a_new_address_is_a_new_line():
    repeat = RepeatFilter(10.0, clock=lambda: 0.0)
    line = "MAVLink autopilot %d proved itself at %s:%d"
    assert repeat.filter(record(line, 1, "127.0.0.1", 5000, repeat_key="autopilot 5000"))
    assert repeat.filter(record(line, 1, "127.0.0.1", 6000, repeat_key="autopilot 6000"))
    assert not repeat.filter(record(line, 1, "127.0.0.1", 6000, repeat_key="autopilot 6000"))
    assert repeat.filter(record(line, 1, "127.0.0.1", 7000))  # masked, every address is one kind:
    assert not repeat.filter(record(line, 1, "127.0.0.1", 8000))  # a new one hidden


def test_what_was_held_back_is_owed_at_stop_once():
    now = [0.0]
    repeat = RepeatFilter(10.0, clock=lambda: now[0])
    for state in ("STANDBY", "ACTIVE") * 40:  # a vehicle flapping its arming at 100 Hz
        repeat.filter(record("%s -> %s: %s", "ACTIVE" if state == "STANDBY" else "STANDBY", state, "x"))
        now[0] += 0.01
    assert repeat.pending() == [
        "ACTIVE -> STANDBY: x [39 more like this in 1 s]",
        "STANDBY -> ACTIVE: x [39 more like this in 1 s]",
    ]
    assert repeat.pending() == []  # owed once
