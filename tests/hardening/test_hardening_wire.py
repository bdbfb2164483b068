"""The lean decoder (smlc_rover.mavlink.wire) under the fuzz command's hostile datagrams.

The service and the SITL decode datagrams with `wire.parse_datagram`: whatever the fuzzer
makes (random bytes, mutated frames with and without a valid CRC, replays, runs of frames),
it must return what pymavlink's parser returns and leave the parser as pymavlink leaves
it, with and without robust parsing (without it, pymavlink raises on bad input: the
parsers are then reset as the service resets its own).
"""

from __future__ import annotations

import random
from typing import Any

import pytest
from mavlink_helpers import same

from smlc_rover.mavlink import wire
from smlc_rover.rig.fuzz_frames import FrameMaker, gcs_corpus, mavlink, vehicle_corpus


def _outcome(parse: Any) -> Any:
    try:
        return parse()
    except Exception as exc:  # without robust parsing pymavlink raises on bad input
        return (type(exc), str(exc))


def _pending(mav: Any) -> tuple[Any, ...]:
    return (
        bytes(mav.buf[mav.buf_index :]),
        mav.expected_length,
        mav.have_prefix_error,
        mav.total_bytes_received,
        mav.total_packets_received,
        mav.total_receive_errors,
    )


@pytest.mark.parametrize("robust", [True, False])
@pytest.mark.parametrize("corpus", [vehicle_corpus, gcs_corpus], ids=["service input", "sitl input"])
def test_fuzzed_datagrams_decode_as_pymavlink(corpus: Any, robust: bool) -> None:
    maker = FrameMaker(random.Random(11), corpus())
    lean, reference = mavlink.MAVLink(None, 0, 0), mavlink.MAVLink(None, 0, 0)
    lean.robust_parsing = reference.robust_parsing = robust
    decoded = 0
    for _ in range(4000):
        data = maker.next()
        got = _outcome(lambda: wire.parse_datagram(lean, data))  # noqa: B023 (called at once)
        want = _outcome(lambda: reference.parse_buffer(data) or [])  # noqa: B023
        assert same(got, want), data.hex()
        assert _pending(lean) == _pending(reference), data.hex()
        if isinstance(want, list):
            decoded += sum(m.get_type() != "BAD_DATA" for m in want)
            maker.remember(data)
        else:  # as the service does after a parser exception
            for mav in (lean, reference):
                mav.buf, mav.buf_index, mav.expected_length = bytearray(), 0, mavlink.HEADER_LEN_V1 + 2
                mav.have_prefix_error = False
    assert decoded > 500 and sum(maker.kinds.values()) == 4000
