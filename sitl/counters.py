"""Counters of input the endpoint ignored, by cause, and the classification of parser rejects.

Exposed as read-only STAT_* parameters, summed in SYS_STATUS.errors_comm, and
reported in a STATUSTEXT at most once per simulated second while they grow.
"""

from __future__ import annotations

import operator
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

from pymavlink import mavutil

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

TRUNCATED = "Truncated frame"
"""The BAD_DATA reason of a partial frame at the end of a UDP datagram (see sitl.links)."""

PARAM_NAMES = {
    "garbage": "STAT_GARBAGE",
    "bad_crc": "STAT_BAD_CRC",
    "malformed": "STAT_MALFORMED",
    "truncated": "STAT_TRUNCATED",
    "unknown": "STAT_UNKNOWN",
    "unsigned": "STAT_UNSIGNED",
    "bad_signature": "STAT_BAD_SIG",
    "foreign": "STAT_FOREIGN",
    "not_for_us": "STAT_NOT_FOR_US",
    "refused": "STAT_THR_REFUSED",
    "fault_dropped": "STAT_FAULT_DROP",
}


@dataclass
class InputCounters:
    """How many inputs were ignored, by cause (see PARAM_NAMES for the parameter of each)."""

    garbage: int = 0
    bad_crc: int = 0
    malformed: int = 0
    truncated: int = 0
    unknown: int = 0
    unsigned: int = 0
    bad_signature: int = 0
    foreign: int = 0
    not_for_us: int = 0
    refused: int = 0
    fault_dropped: int = 0

    def bad_total(self) -> int:
        """Everything rejected as bad input (refused throttle and injected drops excluded)."""
        return sum(_bad_counts(self))

    def summary(self) -> str:
        """The non-zero counters as `name=count` words."""
        return nonzero_summary(self)


_bad_counts = operator.attrgetter(
    *(f.name for f in fields(InputCounters) if f.name not in ("refused", "fault_dropped"))
)
"""The InputCounters that bad_total adds up, read in one call (asked twice a period)."""


def nonzero_summary(counters: DataclassInstance) -> str:
    """The non-zero int fields of a counters dataclass as `name=count` words."""
    counts = ((f.name, getattr(counters, f.name)) for f in fields(counters))
    return " ".join(f"{name}={count}" for name, count in counts if count)


def classify_bad(msg: mavutil.mavlink.MAVLink_message) -> str:
    """The counter a parser reject (BAD_DATA) or an unknown message id belongs to."""
    if msg.get_type().startswith("UNKNOWN_"):
        return "unknown"
    reason = str(msg.reason)
    if reason == "Bad prefix":
        return "garbage"
    if reason == TRUNCATED:
        return "truncated"
    if "CRC" in reason:
        return "bad_crc"
    if reason == "Invalid signature":
        data = msg.data
        signed = len(data) > 2 and data[0] == mavutil.mavlink.PROTOCOL_MARKER_V2 and data[2] & 1
        return "bad_signature" if signed else "unsigned"
    return "malformed"
