"""A lean MAVLink 2 codec for the few message types the service and the SITL exchange every period.

pymavlink spends ~6.5 us encoding a message (header and CRC objects, bytearray copies) and
~7-9 us decoding one (a byte-at-a-time parser state machine, then `decode`); at 100 Hz
with a dozen messages a period that is most of a lockstep period. This module does the
same work for `HOT_MESSAGES` in ~1 us to encode and ~2.5 us to decode, and nothing else:

- Every layout comes from pymavlink's own generated class (msgid, crc_extra, the wire-order
  struct, the field orders, array lengths, extension fields): no byte layout is written here.
- Encoding (`frame`, `send`) is MAVLink 2 as pymavlink's `MAVLink_message._pack` writes it:
  trailing zero bytes of the payload truncated (one byte kept), the sequence number taken
  from and advanced on the pymavlink encoder's own `mav.seq` (the two can be mixed on one
  encoder), the x25 CRC with crc_extra by the fastcrc function pymavlink uses, and, when
  the encoder signs, the signature exactly as `sign_packet` makes it (the encoder's link id,
  timestamp and key; the timestamp advances by at least one per frame). Any other message type is
  packed by pymavlink. A hot message may also be given as `Fields` (`builder`): its
  constructor's values, framed without building pymavlink's object (which costs more than
  the packing itself).
- Decoding (`parse_datagram`) takes the datagram's leading run of whole, unsigned,
  CRC-valid MAVLink 2 frames of a hot type and builds the same message objects pymavlink's
  `decode` builds. A frame in that run that the caller does not read (`decodes`) may be of
  any id pymavlink knows: it is checked as pymavlink checks it (whole, MAVLink 2, no
  incompat flag, the CRC with its crc_extra) and returned as `Undecoded`, its header
  without its payload decoded. Everything from the first other byte on (unknown ids, a
  read id that is not hot, MAVLink 1, signed frames, bad CRC, truncated frames, junk) goes
  to pymavlink's parser exactly as before, decoded, as does the whole datagram when the
  parser has a partial frame buffered, checks signatures, or has a callback. Signed input
  is pymavlink's alone: its acceptance rules (per-stream timestamps, the unsigned-message
  callback, the counters) are policy, not layout. At most `limit` messages
  (FRAMES_PER_DATAGRAM) are read from one datagram; its tail stays unread in the parser's
  buffer, where a datagram link drops it as it drops a partial frame.

tests/mavlink/test_mavlink_wire.py proves the equivalence against pymavlink frame by frame,
tests/hardening/test_hardening_wire.py under the fuzz command's hostile datagrams.
"""

from __future__ import annotations

import hashlib
import operator
import struct
from collections.abc import Callable, Sequence
from typing import Any, cast

from pymavlink import mavutil

from smlc_rover.mavlink.untyped import Codec, Message

mavlink = mavutil.mavlink


def _crc16_python(data: bytes | bytearray, crc: int) -> int:
    """pymavlink's pure-Python x25 CRC, for a pymavlink without fastcrc."""
    accumulator = mavlink.x25crc()
    accumulator.crc = crc
    accumulator.accumulate(data)
    return accumulator.crc


crc16: Callable[[bytes | bytearray, int], int] = mavlink.mcrf4xx or _crc16_python
"""The CRC-16/MCRF4XX (x25) function pymavlink's dialect uses: fastcrc's (else its own)."""

HOT_MESSAGES = (
    "HEARTBEAT",
    "SYS_STATUS",
    "SYSTEM_TIME",
    "GPS_GLOBAL_ORIGIN",
    "HOME_POSITION",
    "ATTITUDE",
    "HIGHRES_IMU",
    "SCALED_IMU",
    "GLOBAL_POSITION_INT",
    "LOCAL_POSITION_NED",
    "VFR_HUD",
    "DISTANCE_SENSOR",
    "EKF_STATUS_REPORT",
    "FOLLOW_TARGET",
    "MANUAL_CONTROL",
    "RC_CHANNELS_OVERRIDE",
    "COMMAND_LONG",
    "COMMAND_ACK",
)
"""What the SITL streams and the service sends or decodes each period (no text fields: those
pymavlink packs through per-message special cases)."""

MAGIC = mavlink.PROTOCOL_MARKER_V2
HEADER = struct.Struct("<BBBBBBHB")
"""The MAVLink 2 header after its magic byte: length, incompat and compat flags, sequence,
system, component, message id (low 16 bits, high 8 bits)."""
HEADER_LEN = 1 + HEADER.size
CRC_LEN = 2
SIGNED = mavlink.MAVLINK_IFLAG_SIGNED
SIGNATURE_STAMP = struct.Struct("<BQ")
FRAMES_PER_DATAGRAM = 256
"""Messages `parse_datagram` reads from one datagram. A 1500-byte datagram holds at most
125 frames; a 64 KB one of 5 000 empty frames took 21 ms to read, two control periods."""
"""Link id and 48-bit timestamp of a signature (the first 7 bytes of this struct)."""


def _picker(indices: Sequence[int]) -> Callable[[Sequence[Any]], tuple[Any, ...]]:
    """A function returning the items at `indices` of a sequence, always as a tuple."""
    if len(indices) == 1:
        (index,) = indices
        return lambda values: (values[index],)
    return operator.itemgetter(*indices)


class Layout:
    """One message type's wire layout, read off pymavlink's generated class `cls`."""

    def __init__(self, cls: Any) -> None:
        self.cls: Any = cls
        self.msgid: int = cls.id
        self.struct: struct.Struct = cls.unpacker
        if "s" in self.struct.format:
            raise ValueError(f"{cls.msgname}: text fields are packed by pymavlink's special cases")
        self.crc_extra = bytes([cls.crc_extra])
        self.size = self.struct.size
        self.id_low, self.id_high = self.msgid & 0xFFFF, self.msgid >> 16
        lengths: list[int] = cls.lengths  # per wire-order field; > 1 for an array
        self.flat = sum(lengths) == len(lengths)
        self.elements = [None if length == 1 else _picker(range(length)) for length in lengths]
        """Per wire-order field: None for a scalar, else what pymavlink's `pack` takes of the
        array (its first `length` items, by index)."""
        self.fields = operator.attrgetter(*cls.ordered_fieldnames)
        """The field values of a message in wire order (arrays as their sequences)."""
        self.index = {name: i for i, name in enumerate(cls.fieldnames)}
        """Declared-order (constructor) position of every field, by name."""
        wire_order = {order: i for i, order in enumerate(cls.orders)}
        self.to_wire = _picker([wire_order[j] for j in range(len(cls.orders))])
        """Constructor-order values to wire order (the inverse of `declared`)."""
        # decode's reordering, computed as pymavlink's `decode` does per message: the
        # constructor takes fields in declared order, `orders` maps each to its wire index.
        self.declared = _picker(cls.orders)
        self.items = [(sum(lengths[:order]), lengths[order]) for order in cls.orders]
        """Declared-order (first struct item, length) of every field, for messages with arrays."""

    def payload(self, msg: Message) -> bytes:
        """The full (untruncated) payload of `msg`, as its pymavlink `pack` would build it."""
        return self.pack(self.fields(msg))

    def pack_declared(self, values: Sequence[Any]) -> bytes:
        """The full payload of field values in constructor order (wire.Fields' values)."""
        if self.flat:
            return self.struct.pack(*self.to_wire(values))
        return self.pack(self.to_wire(values))

    def pack(self, values: Sequence[Any]) -> bytes:
        """The full payload of field values in wire order (arrays as their sequences)."""
        if self.flat:
            return self.struct.pack(*values)
        flat: list[Any] = []
        for value, elements in zip(values, self.elements):
            if elements is None:
                flat.append(value)
            else:
                flat.extend(elements(value))
        return self.struct.pack(*flat)

    def message(self, payload: bytes | bytearray, offset: int = 0) -> Message:
        """The message object pymavlink's `decode` constructs from the payload at `offset`
        (at least `size` bytes; pymavlink ignores what lies beyond)."""
        t = self.struct.unpack_from(payload, offset)
        if self.flat:
            return self.cls(*self.declared(t))
        return self.cls(
            *[t[tip] if length == 1 else list(t[tip : tip + length]) for tip, length in self.items]
        )


MAVLINK2 = mavlink.WIRE_PROTOCOL_VERSION == "2.0"
LAYOUTS: dict[int, Layout] = {
    layout.msgid: layout
    for layout in (
        Layout(mavlink.mavlink_map[getattr(mavlink, f"MAVLINK_MSG_ID_{name}")]) for name in HOT_MESSAGES
    )
    if MAVLINK2
}
"""The hot message types by id; none when pymavlink was imported speaking MAVLink 1 (it then
frames and parses everything itself, as it would without this module)."""
BY_CLASS: dict[type, Layout] = {layout.cls: layout for layout in LAYOUTS.values()}
"""The same by pymavlink class (a message's `id` attribute may be a field: HIGHRES_IMU's)."""
CRC_EXTRAS: dict[int, bytes] = (
    {msgid: bytes([cls.crc_extra]) for msgid, cls in mavlink.mavlink_map.items()} if MAVLINK2 else {}
)
"""The crc_extra of every message id pymavlink knows: what checking a frame that is not
decoded takes (`Undecoded`); none when pymavlink speaks MAVLink 1, as LAYOUTS."""

Decodes = Callable[[int, int], bool]
"""Whether the message of a frame from (system id, message id) is built (`parse_datagram`)."""


class Undecoded:
    """A whole, CRC-valid, unsigned MAVLink 2 frame whose payload was not decoded: what
    pymavlink's message would tell of its header (type, id, sender, frame), no fields."""

    __slots__ = ("_msgbuf", "_msgid", "_system", "_component")

    def __init__(self, msgbuf: bytearray, msgid: int, system: int, component: int) -> None:
        self._msgbuf = msgbuf
        self._msgid = msgid
        self._system = system
        self._component = component

    def get_type(self) -> str:
        """The message's type name, as pymavlink's `get_type`."""
        return cast(str, mavlink.mavlink_map[self._msgid].msgname)

    def get_msgId(self) -> int:
        """The message id, as pymavlink's `get_msgId`."""
        return self._msgid

    def get_srcSystem(self) -> int:
        """The sender's system id, as pymavlink's `get_srcSystem`."""
        return self._system

    def get_srcComponent(self) -> int:
        """The sender's component id, as pymavlink's `get_srcComponent`."""
        return self._component

    def get_msgbuf(self) -> bytearray:
        """The whole frame, as pymavlink's `get_msgbuf`."""
        return self._msgbuf


class Fields:
    """A hot message as the values its pymavlink constructor takes (declared order, every
    field given): `frame` packs them into the frame that message would make. Building
    pymavlink's object costs more than packing it, so the SITL's message builders make these
    (`builder`). A field reads by name, as on the message."""

    __slots__ = ("layout", "values")

    def __init__(self, layout: Layout, values: tuple[Any, ...]) -> None:
        if len(values) != len(layout.index):
            raise TypeError(f"{layout.cls.msgname}: {len(values)} values for {len(layout.index)} fields")
        self.layout = layout
        self.values = values

    def __getattr__(self, name: str) -> Any:
        index = self.layout.index.get(name)
        if index is None:
            raise AttributeError(name)
        return self.values[index]

    def message(self) -> Message:
        """The pymavlink message of these values."""
        return self.layout.cls(*self.values)

    def get_type(self) -> str:
        """The message's type name, as pymavlink's `get_type`."""
        return cast(str, self.layout.cls.msgname)


def builder(cls: Any) -> Callable[..., Message]:
    """What builds an encodable `cls` message from its constructor's positional values:
    `Fields` for a hot type, the pymavlink class itself for any other (and for every type
    when pymavlink speaks MAVLink 1). Values left out take the constructor's defaults, as
    the constructor does (MAVLink 2 extension fields: 0)."""
    layout = BY_CLASS.get(cls)
    if layout is None:
        return cast(Callable[..., Message], cls)
    defaults: tuple[Any, ...] = cls.__init__.__defaults__ or ()
    fields = len(layout.index)

    def build(*values: Any) -> Fields:
        missing = fields - len(values)
        if 0 < missing <= len(defaults):  # trailing fields the constructor defaults
            values += defaults[-missing:]
        return Fields(layout, values)  # too few or too many: its TypeError names the type

    return build


def frame(mav: Codec, msg: Message) -> bytes:
    """The frame `mav.send(msg)` would write (MAVLink 2), advancing `mav.seq` as it does.

    `msg` is a pymavlink message or `Fields`. Unlike pymavlink's `pack`, a hot message object
    is left as it was built (pymavlink also records the frame's header, payload and CRC on
    it; nothing here reads them back).
    """
    if type(msg) is Fields:
        data = _frame(mav, msg.layout, msg.layout.pack_declared(msg.values))
    else:
        layout = BY_CLASS.get(type(msg))
        data = msg.pack(mav) if layout is None else _frame(mav, layout, layout.payload(msg))
    mav.seq = (mav.seq + 1) % 256
    return data


def _frame(mav: Codec, layout: Layout, payload: bytes) -> bytes:
    """The MAVLink 2 frame of a full payload from `mav` (its sequence number and signing)."""
    payload = payload.rstrip(b"\x00") or b"\x00"
    signing = mav.signing
    header = HEADER.pack(
        len(payload),
        SIGNED if signing.sign_outgoing else 0,
        0,
        mav.seq,
        mav.srcSystem,
        mav.srcComponent,
        layout.id_low,
        layout.id_high,
    )
    body = header + payload
    crc = crc16(layout.crc_extra, crc16(body, 0xFFFF))
    data = b"\xfd" + body + crc.to_bytes(2, "little")
    return _signed(signing, data) if signing.sign_outgoing else data


def _signed(signing: Any, data: bytes) -> bytes:
    """`data` with its signature appended, as pymavlink's `sign_packet` makes it (the next
    frame's timestamp one more: signing.ClockedSigning keeps it on the wall clock)."""
    timestamp = signing.timestamp
    data += SIGNATURE_STAMP.pack(signing.link_id, timestamp)[:7]
    signature = hashlib.sha256(signing.secret_key + data).digest()[:6]
    signing.timestamp = timestamp + 1
    return data + signature


def send(mav: Codec, msg: Message) -> None:
    """`mav.send(msg)`: write the frame to mav.file and count it as pymavlink does (a write
    that raises leaves the sequence number as it was, as pymavlink's does)."""
    seq = mav.seq
    data = frame(mav, msg)
    try:
        mav.file.write(data)
    except BaseException:
        mav.seq = seq
        raise
    mav.total_packets_sent += 1
    mav.total_bytes_sent += len(data)
    callback, args, kwargs = mav.send_callback, mav.send_callback_args, mav.send_callback_kwargs
    if callback is not None and args is not None and kwargs is not None:
        callback(msg, *args, **kwargs)


def _lean(mav: Codec) -> bool:
    """Whether `mav`'s parser is in the state the lean decoder assumes: nothing buffered, no
    signature checks, no callback."""
    return not mav.buf and mav.signing.secret_key is None and mav.callback is None


def parse_datagram(
    mav: Codec, data: bytes, decodes: Decodes | None = None, limit: int = FRAMES_PER_DATAGRAM
) -> list[Message]:
    """The messages `mav.parse_buffer(data)` returns (as a list), parser state included, up
    to `limit` of them; the rest of `data` stays in `mav`'s buffer.

    Whole hot frames at the start of `data` are decoded here; the rest goes to pymavlink.
    `decodes(system, msgid)`: whether the caller reads that message (None: every one). A
    frame of the leading run that it does not read, of any id pymavlink knows, is checked
    as pymavlink checks it and returned as `Undecoded`: building the message is most of a
    decode. What pymavlink parses comes decoded, as before.
    """
    if not _lean(mav):
        return _parse_buffer(mav, data, limit)
    out: list[Message] = []
    start, end = 0, len(data)
    unpack_header, layouts, crc_extras = HEADER.unpack_from, LAYOUTS, CRC_EXTRAS
    new_header = mavlink.MAVLink_header
    while len(out) < limit and end - start >= HEADER_LEN + CRC_LEN and data[start] == MAGIC:
        mlen, incompat, compat, seq, system, component, id_low, id_high = unpack_header(data, start + 1)
        msgid = id_low | id_high << 16
        stop = start + HEADER_LEN + mlen + CRC_LEN
        if incompat or stop > end:
            break  # signed (or other flags), or cut short: pymavlink's
        read = decodes is None or decodes(system, msgid)
        layout = layouts.get(msgid) if read else None
        crc_extra = crc_extras.get(msgid)
        if crc_extra is None or (read and layout is None):
            break  # an id pymavlink does not know, or one read that only pymavlink decodes
        msgbuf = bytearray(data[start:stop])
        crc = crc16(crc_extra, crc16(msgbuf[1:-CRC_LEN], 0xFFFF))
        if crc != msgbuf[-2] | msgbuf[-1] << 8:
            break
        if layout is None:
            out.append(Undecoded(msgbuf, msgid, system, component))
            start = stop
            continue
        if mlen < layout.size:  # truncated trailing zeros, as pymavlink pads them back
            msg = layout.message(msgbuf[HEADER_LEN:-CRC_LEN] + bytes(layout.size - mlen))
        else:
            msg = layout.message(data, start + HEADER_LEN)
        msg._msgbuf = msgbuf
        msg._payload = msgbuf[6:-CRC_LEN]  # sic: pymavlink's decode slices a v1 header's length
        msg._crc = crc
        msg._header = new_header(msgid, incompat, compat, mlen, seq, system, component)
        out.append(msg)
        start = stop
    if start:  # the parser's bookkeeping, as parse_char and its state machine leave it
        mav.total_bytes_received += start
        mav.total_packets_received += len(out)
        mav.expected_length = HEADER_LEN + CRC_LEN
        mav.have_prefix_error = False
    if start < end:
        rest = data[start:] if start else data
        out.extend(_parse_buffer(mav, rest, limit - len(out)))
    return out


def _parse_buffer(mav: Codec, data: bytes, limit: int) -> list[Message]:
    """`mav.parse_buffer(data)` as a list, stopping after `limit` messages; what is left of
    `data` stays in `mav`'s buffer, unread."""
    if limit <= 0:
        mav.buf.extend(data)
        return []
    out: list[Message] = []
    msg = mav.parse_char(data)
    while msg is not None:
        out.append(msg)
        if len(out) >= limit:
            break
        msg = mav.parse_char(b"")
    return out
