"""Message-rate requests (MAV_CMD_SET_MESSAGE_INTERVAL) tracked without blocking the loop.

COMMAND_ACK carries the command id but not its parameters, so two SET_MESSAGE_INTERVAL
commands in flight could not be told apart: requests are queued and one is in flight at
a time, resent every `timeout` seconds (with COMMAND_LONG.confirmation counting the
resends, as the command protocol asks) until acknowledged or `retries` resends are used.
Time comes from the caller, so this is pure and testable.

ArduPilot answers ACCEPTED, or FAILED for a message it cannot stream; param2 is the
interval in us, 0 = default rate, -1 = stop; sub-ms intervals become 1 ms, more than
60 s become 60 s (GCS_MAVLINK::set_message_interval, libraries/GCS_MAVLink/GCS_Common.cpp).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass

from smlc_rover.mavlink.encoders import interval_us

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_IN_PROGRESS = 5


@dataclass(frozen=True, slots=True)
class IntervalAttempt:
    """One COMMAND_LONG to send now: the message id, its interval [us] and the confirmation."""

    message_id: int
    interval_us: int
    confirmation: int


@dataclass(frozen=True, slots=True)
class IntervalResult:
    """How a rate request ended: the MAV_RESULT, or None if no COMMAND_ACK came back."""

    message_id: int
    rate_hz: float
    result: int | None
    attempts: int

    @property
    def accepted(self) -> bool:
        """True when the autopilot accepted the rate."""
        return self.result == MAV_RESULT_ACCEPTED


@dataclass(slots=True)
class _Request:
    message_id: int
    rate_hz: float
    interval_us: int
    attempts: int = 0
    deadline: float = 0.0


class IntervalRequests:
    """A queue of rate requests with at most one awaiting its COMMAND_ACK."""

    def __init__(self, command_timeout: float, command_retries: int) -> None:
        self._timeout = command_timeout
        self._retries = command_retries
        self._queue: deque[_Request] = deque()

    def __len__(self) -> int:
        return len(self._queue)

    def add(self, rates: Mapping[int, float]) -> None:
        """Queue a rate [Hz] per message id; a newer request for a queued id replaces it."""
        requests = [_Request(m, hz, interval_us(m, hz)) for m, hz in rates.items()]
        ids = {r.message_id for r in requests}
        in_flight = self._queue[0] if self._queue and self._queue[0].attempts else None
        kept = [r for r in self._queue if r is in_flight or r.message_id not in ids]
        self._queue = deque(kept + requests)

    def tick(self, now: float) -> tuple[IntervalResult | None, IntervalAttempt | None]:
        """What is due at `now`: a request given up on (no ack), and the command to send."""
        if not self._queue:
            return None, None
        head = self._queue[0]
        if head.attempts and now < head.deadline:
            return None, None
        given_up = None
        if head.attempts > self._retries:
            self._queue.popleft()
            given_up = IntervalResult(head.message_id, head.rate_hz, None, head.attempts)
            if not self._queue:
                return given_up, None
            head = self._queue[0]
        head.attempts += 1
        head.deadline = now + self._timeout
        return given_up, IntervalAttempt(head.message_id, head.interval_us, head.attempts - 1)

    def acknowledge(self, result: int, now: float) -> IntervalResult | None:
        """Settle the request in flight with a COMMAND_ACK result; None if nothing was in
        flight, or the autopilot says it is still working on it."""
        if not self._queue or not self._queue[0].attempts:
            return None
        head = self._queue[0]
        if result == MAV_RESULT_IN_PROGRESS:
            head.deadline = now + self._timeout
            return None
        self._queue.popleft()
        return IntervalResult(head.message_id, head.rate_hz, result, head.attempts)
