"""The lean codec (smlc_rover.mavlink.wire) against pymavlink: same bytes out, same messages in.

Every hot message type is encoded with random field values (zeros often, so that trailing
fields and extensions are truncated; NaN and infinities too) by both codecs from identical
encoder states, and the frames must be byte for byte equal, with the same sequence
numbers and signing timestamps afterwards. Datagrams mixing hot frames with everything
the lean decoder leaves to pymavlink (other ids, MAVLink 1, signed, bad CRC, cut short,
junk) are parsed by both, and the messages and the parser's state must be equal.
"""

from __future__ import annotations

import io
import math
import random
import re
import struct
from collections.abc import Callable
from typing import Any

import pytest
from mavlink_helpers import mavlink, same

from smlc_rover.mavlink import wire

HOT = [mavlink.mavlink_map[getattr(mavlink, f"MAVLINK_MSG_ID_{name}")] for name in wire.HOT_MESSAGES]
COLD = [
    mavlink.MAVLink_param_value_message,
    mavlink.MAVLink_statustext_message,
    mavlink.MAVLink_timesync_message,
]
INT_RANGES = {
    "B": (0, 2**8 - 1),
    "b": (-(2**7), 2**7 - 1),
    "H": (0, 2**16 - 1),
    "h": (-(2**15), 2**15 - 1),
    "I": (0, 2**32 - 1),
    "i": (-(2**31), 2**31 - 1),
    "Q": (0, 2**64 - 1),
    "q": (-(2**63), 2**63 - 1),
}
PARSER_STATE = (
    "expected_length",
    "have_prefix_error",
    "total_bytes_received",
    "total_packets_received",
    "total_receive_errors",
)


def _codes(cls: type) -> list[str]:
    """The struct code of every wire-order field of a pymavlink message class."""
    items = [
        code
        for count, code in re.findall(r"(\d*)([a-zA-Z])", cls.unpacker.format)
        for _ in range(int(count or 1))
    ]
    codes, i = [], 0
    for length in cls.lengths:
        codes.append(items[i])
        i += length
    return codes


def _scalar(rng: random.Random, code: str) -> Any:
    """A random value for one struct item: often 0, floats sometimes NaN or infinite."""
    if rng.random() < 0.3:
        return 0.0 if code in "fd" else 0
    if code in "fd":
        special = rng.random()
        if special < 0.05:
            return rng.choice([math.nan, math.inf, -math.inf, -0.0])
        value = rng.uniform(-1e6, 1e6) * 10 ** rng.randint(-6, 3)
        return struct.unpack("<f", struct.pack("<f", value))[0] if code == "f" else value
    lo, hi = INT_RANGES[code]
    return rng.randint(lo, hi)


def random_message(rng: random.Random, cls: Any) -> Any:
    """A message of `cls` with random fields; a random suffix of the wire fields is zero."""
    zero_from = (
        rng.randint(0, len(cls.ordered_fieldnames)) if rng.random() < 0.4 else len(cls.ordered_fieldnames)
    )
    values = {}
    for j, (name, code, length) in enumerate(zip(cls.ordered_fieldnames, _codes(cls), cls.lengths)):
        if j >= zero_from:
            value: Any = [0] * length if length > 1 else 0
        elif length > 1:
            value = [_scalar(rng, code) for _ in range(length)]
        else:
            value = _scalar(rng, code)
        values[name] = value
    return cls(**values)


def encoder(rng: random.Random, signing: bool = False) -> tuple[Any, Any]:
    """Two pymavlink encoders in the same random state (ids, sequence, signing)."""
    system, component, seq = rng.randint(0, 255), rng.randint(0, 255), rng.randint(0, 255)
    key, link_id, stamp = rng.randbytes(32), rng.randint(0, 255), rng.randint(0, 2**48 - 1000)
    pair = []
    for _ in range(2):
        mav = mavlink.MAVLink(io.BytesIO(), system, component)
        mav.seq = seq
        if signing:
            mav.signing.secret_key, mav.signing.sign_outgoing = key, True
            mav.signing.link_id, mav.signing.timestamp = link_id, stamp
        pair.append(mav)
    return pair[0], pair[1]


def pymavlink_frame(mav: Any, msg: Any) -> bytes:
    """What pymavlink writes for `msg` (as MAVLink.send, without the write)."""
    data = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return data


def parser() -> Any:
    """A pymavlink parser as the service's and the SITL's links use it (robust parsing)."""
    mav = mavlink.MAVLink(None, 0, 0)
    mav.robust_parsing = True
    return mav


def state(mav: Any) -> tuple[Any, ...]:
    """The parser's state: the bytes it still holds, its counters and flags. (pymavlink keeps
    the consumed start of a datagram in its buffer until the buffer empties, the lean decoder
    hands it only the rest: the bytes still pending are what the next datagram meets.)"""
    return (bytes(mav.buf[mav.buf_index :]), *(getattr(mav, name) for name in PARSER_STATE))


@pytest.mark.parametrize("cls", HOT, ids=lambda c: c.msgname)
def test_encoded_frames_equal_pymavlink(cls: Any) -> None:
    rng = random.Random(cls.id)
    lean, reference = encoder(rng)
    truncated = 0
    for _ in range(400):
        msg = random_message(rng, cls)
        data = wire.frame(lean, msg)
        assert data == pymavlink_frame(reference, msg), msg
        assert lean.seq == reference.seq
        truncated += data[1] < cls.unpacker.size
    assert truncated > 100, "zero tails must be exercised"


def as_fields(msg: Any) -> wire.Fields:
    """`msg`'s values as its constructor takes them, as the SITL's builders give them."""
    return wire.builder(type(msg))(*(getattr(msg, name) for name in msg.fieldnames))


@pytest.mark.parametrize("cls", HOT, ids=lambda c: c.msgname)
@pytest.mark.parametrize("signing", [False, True], ids=["unsigned", "signed"])
def test_frames_of_field_values_equal_pymavlink(cls: Any, signing: bool) -> None:
    """wire.Fields (no pymavlink object built) frame as the message of the same values."""
    rng = random.Random(3000 + cls.id + signing)
    lean, reference = encoder(rng, signing)
    for _ in range(300):
        msg = random_message(rng, cls)
        fields = as_fields(msg)
        assert same(vars(fields.message()), vars(cls(*fields.values)))
        assert wire.frame(lean, fields) == pymavlink_frame(reference, msg), msg
        assert (lean.seq, lean.signing.timestamp) == (reference.seq, reference.signing.timestamp)


def test_fields_read_by_name_and_need_every_value_the_constructor_needs() -> None:
    msg = mavlink.MAVLink_highres_imu_message(*range(15), id=7)
    fields = as_fields(msg)
    assert (fields.time_usec, fields.fields_updated, fields.id) == (0, 14, 7)
    assert fields.get_type() == msg.get_type() == "HIGHRES_IMU"
    with pytest.raises(AttributeError):
        fields.no_such_field  # noqa: B018
    build = wire.builder(mavlink.MAVLink_highres_imu_message)
    defaulted = build(*range(15))  # the extension field `id` left out: 0, as pymavlink's
    lean, reference = (mavlink.MAVLink(io.BytesIO(), 1, 1) for _ in range(2))
    plain = mavlink.MAVLink_highres_imu_message(*range(15))
    assert defaulted.id == 0 and wire.frame(lean, defaulted) == pymavlink_frame(reference, plain)
    with pytest.raises(TypeError, match="HIGHRES_IMU: 14 values for 16 fields"):
        build(*range(14))  # a field without a default left out
    assert wire.builder(COLD[0]) is COLD[0]  # other types: pymavlink builds and packs them


@pytest.mark.parametrize("cls", HOT, ids=lambda c: c.msgname)
def test_signed_frames_equal_pymavlink(cls: Any) -> None:
    rng = random.Random(1000 + cls.id)
    lean, reference = encoder(rng, signing=True)
    for _ in range(100):
        msg = random_message(rng, cls)
        assert wire.frame(lean, msg) == pymavlink_frame(reference, msg)
        assert (lean.seq, lean.signing.timestamp) == (reference.seq, reference.signing.timestamp)


def test_all_zero_payload_keeps_one_byte() -> None:
    lean, reference = encoder(random.Random(1))
    for cls in HOT:
        msg = random_message(random.Random(0), cls)
        for name in cls.ordered_fieldnames:
            setattr(msg, name, [0] * len(getattr(msg, name)) if isinstance(getattr(msg, name), list) else 0)
        data = wire.frame(lean, msg)
        assert data == pymavlink_frame(reference, msg)
        assert data[1] == 1


def test_sequence_is_shared_with_pymavlink_and_wraps() -> None:
    """Frames from wire.send and mav.send mixed on one encoder number on, through 255 -> 0."""
    rng = random.Random(2)
    lean, reference = encoder(rng)
    lean.seq = reference.seq = 250
    for i in range(600):
        msg = random_message(rng, rng.choice(HOT + COLD[2:]))
        if i % 3 == 0:
            lean.send(msg)
        else:
            wire.send(lean, msg)
        reference.send(msg)
        assert lean.seq == reference.seq
    assert lean.file.getvalue() == reference.file.getvalue()
    assert (lean.total_packets_sent, lean.total_bytes_sent) == (600, reference.total_bytes_sent)


class _RefusingFile:
    """A transport whose every write fails, as a socket with no route does."""

    def write(self, data: bytes) -> None:
        raise OSError("no route")


def test_a_failed_write_leaves_the_sequence_as_pymavlink_does() -> None:
    lean, reference = encoder(random.Random(5))
    seq = lean.seq
    lean.file = reference.file = _RefusingFile()
    msg = mavlink.MAVLink_system_time_message(1, 2)
    for mav, send in ((lean, lambda: wire.send(lean, msg)), (reference, lambda: reference.send(msg))):
        with pytest.raises(OSError):
            send()
        assert (mav.seq, mav.total_packets_sent) == (seq, 0)


def test_send_calls_the_send_callback_as_pymavlink() -> None:
    lean, reference = encoder(random.Random(3))
    seen: list[tuple[str, Any, Any]] = []
    for mav, tag in ((lean, "lean"), (reference, "reference")):
        mav.set_send_callback(lambda msg, tag, key=None: seen.append((tag, msg.get_type(), key)), tag, key=1)
    msg = mavlink.MAVLink_system_time_message(1, 2)
    wire.send(lean, msg)
    reference.send(msg)
    assert seen == [("lean", "SYSTEM_TIME", 1), ("reference", "SYSTEM_TIME", 1)]


def test_other_messages_are_packed_by_pymavlink() -> None:
    rng = random.Random(4)
    lean, reference = encoder(rng)
    for msg in (
        mavlink.MAVLink_param_value_message(b"SYSID_MYGCS", 255.0, 1, 10, 3),
        mavlink.MAVLink_statustext_message(6, b"hello", 0, 0),
        mavlink.MAVLink_timesync_message(0, 12345),
    ):
        assert wire.frame(lean, msg) == pymavlink_frame(reference, msg)


def test_text_messages_have_no_lean_layout() -> None:
    with pytest.raises(ValueError, match="text fields"):
        wire.Layout(mavlink.MAVLink_statustext_message)


@pytest.mark.parametrize("cls", HOT, ids=lambda c: c.msgname)
def test_decoded_messages_equal_pymavlink(cls: Any) -> None:
    rng = random.Random(2000 + cls.id)
    source, _ = encoder(rng)
    lean, reference = parser(), parser()
    for _ in range(300):
        frames = [wire.frame(source, random_message(rng, cls)) for _ in range(rng.randint(1, 4))]
        data = b"".join(frames)
        got, want = wire.parse_datagram(lean, data), reference.parse_buffer(data)
        assert len(want) == len(frames) and same(got, want)
        assert same(state(lean), state(reference))


Segment = Callable[[random.Random], bytes]


def _segments(source: Any, signer: Any) -> list[Segment]:
    """Ways of making a piece of a hostile datagram."""

    def hot(rng: random.Random) -> bytes:
        return wire.frame(source, random_message(rng, rng.choice(HOT)))

    def cold(rng: random.Random) -> bytes:
        return pymavlink_frame(source, random_message(rng, COLD[2]))

    def mavlink1(rng: random.Random) -> bytes:
        data = random_message(rng, rng.choice(HOT)).pack(source, force_mavlink1=True)
        return data

    def signed(rng: random.Random) -> bytes:
        return wire.frame(signer, random_message(rng, rng.choice(HOT)))

    def bad_crc(rng: random.Random) -> bytes:
        data = bytearray(hot(rng))
        data[rng.randrange(1, len(data))] ^= 1 << rng.randrange(8)
        return bytes(data)

    def cut(rng: random.Random) -> bytes:
        data = hot(rng)
        return data[: rng.randrange(1, len(data))]

    def junk(rng: random.Random) -> bytes:
        return rng.randbytes(rng.randint(1, 40))

    def unknown_id(rng: random.Random) -> bytes:
        body = wire.HEADER.pack(3, 0, 0, 7, 1, 1, 0xFFFF, 0xAB) + b"abc"
        return b"\xfd" + body + wire.crc16(body, 0xFFFF).to_bytes(2, "little")

    def bad_incompat(rng: random.Random) -> bytes:
        data = bytearray(hot(rng))
        data[2] = rng.choice([2, 4, 0x80])
        return bytes(data)

    return [hot, hot, hot, cold, mavlink1, signed, bad_crc, cut, junk, unknown_id, bad_incompat]


def _hostile_datagrams(rng: random.Random, count: int) -> list[bytes]:
    source, _ = encoder(rng)
    signer, _ = encoder(rng, signing=True)
    segments = _segments(source, signer)
    return [b"".join(rng.choice(segments)(rng) for _ in range(rng.randint(1, 8))) for _ in range(count)]


def test_hostile_datagrams_parse_as_pymavlink() -> None:
    """Parser state is carried from datagram to datagram (a cut frame waits for more bytes)."""
    rng = random.Random(5)
    lean, reference = parser(), parser()
    kinds: set[str] = set()
    for data in _hostile_datagrams(rng, 3000):
        got, want = wire.parse_datagram(lean, data), reference.parse_buffer(data) or []
        assert same(got, want), data.hex()
        assert same(state(lean), state(reference)), data.hex()
        kinds.update(m.get_type() for m in want)
    assert {"BAD_DATA", f"UNKNOWN_{0xABFFFF}", "TIMESYNC", "LOCAL_POSITION_NED"} <= kinds


def test_hostile_datagrams_raise_as_pymavlink_without_robust_parsing() -> None:
    rng = random.Random(6)
    lean, reference = parser(), parser()
    lean.robust_parsing = reference.robust_parsing = False
    raised = 0
    for data in _hostile_datagrams(rng, 1000):
        outcomes = []
        for parse in (wire.parse_datagram, lambda mav, data: mav.parse_buffer(data) or []):
            try:
                outcomes.append(parse(lean if parse is wire.parse_datagram else reference, data))
            except Exception as exc:  # pymavlink raises MAVError, and others on some input
                outcomes.append((type(exc), str(exc)))
        assert same(outcomes[0], outcomes[1]), data.hex()
        assert same(state(lean), state(reference))
        raised += isinstance(outcomes[1], tuple)
    assert raised > 50


def test_signature_checking_parser_is_pymavlink_alone() -> None:
    """With a signing key the parser checks signatures: every frame goes through pymavlink."""
    rng = random.Random(7)
    lean, reference = parser(), parser()
    for mav in (lean, reference):
        mav.signing.secret_key = b"k" * 32
        mav.signing.allow_unsigned_callback = lambda _mav, msgid: msgid == mavlink.MAVLINK_MSG_ID_HEARTBEAT
    for data in _hostile_datagrams(rng, 500):
        assert same(wire.parse_datagram(lean, data), reference.parse_buffer(data) or [])
        assert same(state(lean), state(reference))
        assert lean.signing.reject_count == reference.signing.reject_count


def _header(msg: Any) -> tuple[Any, ...]:
    """What a message tells of its frame without its fields (all an Undecoded tells)."""
    return (msg.get_type(), msg.get_msgId(), msg.get_srcSystem(), msg.get_srcComponent(), msg.get_msgbuf())


def _text_frames(rng: random.Random, source: Any) -> bytes:
    """Frames of types with text fields (no lean layout), as pymavlink writes them."""
    texts = [COLD[0](b"SYSID_MYGCS", 255.0, 1, 10, 3), COLD[1](6, rng.randbytes(8).hex().encode(), 0, 0)]
    return b"".join(pymavlink_frame(source, msg) for msg in rng.sample(texts, rng.randint(1, 2)))


def test_frames_not_read_are_checked_but_not_decoded() -> None:
    """parse_datagram(..., decodes) is pymavlink's parse, parser state included, but for the
    frames of the leading run that are not read, of any id pymavlink knows: those are
    Undecoded, with the header and frame of pymavlink's message. What pymavlink parses
    (after the run) comes decoded, read or not."""
    rng = random.Random(8)
    unread = frozenset(cls.id for cls in rng.sample(HOT, len(HOT) // 2)) | {cls.id for cls in COLD}
    source, _ = encoder(rng)
    lean, reference = parser(), parser()
    undecoded: set[str] = set()
    decoded_unread = 0
    for data in _hostile_datagrams(rng, 3000):
        data = _text_frames(rng, source) + data if rng.random() < 0.3 else data
        want = reference.parse_buffer(data) or []
        got = wire.parse_datagram(lean, data, lambda _system, msgid: msgid not in unread)
        assert len(got) == len(want), data.hex()
        for mine, theirs in zip(got, want):
            if type(mine) is wire.Undecoded:
                assert theirs.get_msgId() in unread and _header(mine) == _header(theirs), data.hex()
                undecoded.add(mine.get_type())
            else:
                assert same(mine, theirs), data.hex()
                decoded_unread += theirs.get_msgId() in unread
        assert same(state(lean), state(reference)), data.hex()
    assert {"PARAM_VALUE", "STATUSTEXT", "TIMESYNC"} <= undecoded  # not hot: no lean layout
    assert len(undecoded) == len(unread) and decoded_unread > 100


def test_whether_a_frame_is_read_may_depend_on_its_sender() -> None:
    vehicle, lead = mavlink.MAVLink(io.BytesIO(), 1, 1), mavlink.MAVLink(io.BytesIO(), 2, 1)
    msg = mavlink.MAVLink_global_position_int_message(1000, 470000000, 80000000, 0, 0, 100, 0, 0, 0)
    data = pymavlink_frame(vehicle, msg) + pymavlink_frame(lead, msg)
    got = wire.parse_datagram(parser(), data, lambda system, _msgid: system == 2)
    assert [type(m) for m in got] == [wire.Undecoded, mavlink.MAVLink_global_position_int_message]
    assert got[0].get_srcSystem() == 1 and got[1].lat == 470000000


@pytest.mark.parametrize("kind", ["hot", "cold", "hot then cold"])
def test_a_datagram_yields_at_most_its_limit_and_leaves_the_rest_unread(kind: str) -> None:
    """A datagram of more frames than FRAMES_PER_DATAGRAM: the first `limit` as pymavlink
    parses them, whether the lean decoder or pymavlink reads them; the rest still buffered."""
    rng = random.Random(kind)
    lean, source = encoder(rng)
    cold = [mavlink.MAVLink_timesync_message]  # pymavlink's alone (random_message has no strings)
    classes = {"hot": HOT, "cold": cold, "hot then cold": None}[kind]
    frames = [
        pymavlink_frame(source, random_message(rng, rng.choice(classes or (HOT if i < 100 else cold))))
        for i in range(wire.FRAMES_PER_DATAGRAM + 50)
    ]
    data = b"".join(frames)
    want = parser().parse_buffer(data) or []
    got = wire.parse_datagram(lean, data)
    assert len(want) == len(frames) and len(got) == wire.FRAMES_PER_DATAGRAM
    assert same(got, want[: wire.FRAMES_PER_DATAGRAM])
    assert bytes(lean.buf[lean.buf_index :]) == b"".join(frames[wire.FRAMES_PER_DATAGRAM :])
    assert len(wire.parse_datagram(parser(), data, limit=3)) == 3
