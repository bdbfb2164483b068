"""VehicleLink: the typed facade the service loop calls, over one pymavlink connection.

Nothing here blocks except `wait_heartbeat`: `poll` drains what has arrived, rate
requests are resent from `poll` until acknowledged, sends never wait. Hostile input
(random bytes, truncated frames, bad CRC, unknown ids, bad or missing signatures,
MAVLink 1 frames, other system ids) is dropped and counted, never raised. On UDP the link
talks to one autopilot address (smlc_rover.mavlink.pinning): senders from anywhere else
are dropped unread and counted as strangers, and nothing is ever sent to them. The lead is
a peer of its own only if its samples are read (`reads` has LeadSample; not when the lead
comes from the range sensor). While a peer is unproven, strangers are read within a byte
budget (mavlink.udp.STRANGER_BYTES_PER_S), so that a flood cannot starve the autopilot.

Only what is read is decoded: the messages the Decoder has a handler for (the kinds of
sample the link's user reads, `reads`) and the COMMAND_ACKs of the rate requests. On a
datagram link every other frame that wire.parse_datagram takes is checked (CRC) but its
payload never unpacked (wire.Undecoded); it is admitted, pins and keeps its peer alive, and
is counted (received by type, foreign, MAVLink 1) as a decoded one, and the Decoder counts
it ignored as "not used". Signed links and serial/TCP streams are pymavlink's parser's
alone, which decodes everything, as before.

Checked in ArduPilot's sources: MANUAL_CONTROL and RC_CHANNELS_OVERRIDE are accepted only
from the GCS system id (SYSID_MYGCS, default 255; MAV_GCS_SYSID with an optional range
MAV_GCS_SYSID_HI on recent versions, libraries/GCS_MAVLink/GCS.cpp) and MANUAL_CONTROL
only with target = the vehicle's own system id; both count as a GCS heartbeat for the
failsafe (GCS_MAVLINK handle_manual_control / handle_rc_channels_override, Rover's
GCS_Mavlink.cpp). Overrides expire after RC_OVERRIDE_TIME (default 3 s, 0 disables
overrides, -1 never expires; libraries/RC_Channel/RC_Channels_VarInfo.h). ArduPilot
switches a MAVLink2-configured port to sending MAVLink 2 once it receives MAVLink 2
(GCS_MAVLINK::packetReceived), so our own MAVLink 2 heartbeat upgrades the link.
"""

from __future__ import annotations

import logging
import math
import time
from collections import Counter
from collections.abc import Callable, Collection, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from pymavlink import mavutil

from smlc_rover.core.types import StateLimits
from smlc_rover.mavlink import wire
from smlc_rover.mavlink.config import MavlinkSettings
from smlc_rover.mavlink.connection import open_connection
from smlc_rover.mavlink.encoders import (
    INT16_MAX,
    manual_control_z,
    rc_override_channels,
    rc_pwm,
)
from smlc_rover.mavlink.intervals import IntervalRequests, IntervalResult
from smlc_rover.mavlink.messages import (
    DEFAULT_LIMITS,
    SAMPLE_KINDS,
    Decoder,
    Invalid,
    LeadSample,
    Sample,
    VehicleStatus,
)
from smlc_rover.mavlink.pinning import PeerPins, RecentAddresses, resolve_address
from smlc_rover.mavlink.udp import Address, PinnedUdp
from smlc_rover.spin_wait import select_readable

mavlink = mavutil.mavlink
log = logging.getLogger(__name__)

Event = Sample | IntervalResult
_READ_CHUNK = 4096
_SIGNATURE_REASON = "Invalid signature"
# What the loop sends every step, built as wire.Fields (pymavlink's message objects cost more
# to build than the frame does to pack); the frames are the same.
_MANUAL_CONTROL = wire.builder(mavlink.MAVLink_manual_control_message)
_RC_CHANNELS_OVERRIDE = wire.builder(mavlink.MAVLink_rc_channels_override_message)
_SYSTEM_TIME = wire.builder(mavlink.MAVLink_system_time_message)
VEHICLE_SENDERS_KEPT = 1024
"""How many of the addresses the vehicle system spoke from are remembered (the newest; about
200 kB), so that none of them is pinned as the lead."""


@dataclass(frozen=True, slots=True)
class LinkCounters:
    """A snapshot of what the link has seen and sent since it opened. `received` counts the
    MAVLink 2 messages of the vehicle and lead systems by type, decoded or not."""

    received: dict[str, int]
    sent: dict[str, int]
    foreign: dict[int, int]
    ignored: dict[str, int]
    bad_data: int
    signing_rejected: int
    mavlink1_dropped: int
    unknown_messages: int
    invalid_samples: int
    stray_acks: int
    nonfinite_throttle: int
    receive_errors: int
    send_errors: int
    strangers: int
    unsent: int
    peers_pinned: int
    peers_released: int

    @property
    def foreign_total(self) -> int:
        """Messages from system ids that are neither the vehicle nor the lead."""
        return sum(self.foreign.values())


class VehicleLink:
    """One MAVLink connection to the vehicle's autopilot (and the lead system, if any)."""

    def __init__(
        self,
        settings: MavlinkSettings,
        connection: Any,
        datagram: bool,
        clock: Callable[[], float] = time.monotonic,
        limits: StateLimits = DEFAULT_LIMITS,
        reads: Collection[type] = SAMPLE_KINDS,
    ) -> None:
        """reads: the kinds of sample the caller reads (messages.Sample's); no other message's
        payload is decoded."""
        self._s = settings
        self._conn = connection
        self._datagram = datagram
        self._clock = clock
        self._decoder = Decoder(settings, limits, reads)
        self._intervals = IntervalRequests(settings.command_timeout, settings.command_retries)
        self._accepted = {settings.vehicle_system} | (
            {settings.lead_system} if settings.lead_system is not None else set()
        )
        self._decoded = self._decoder.handled | {
            (system, mavlink.MAVLINK_MSG_ID_COMMAND_ACK) for system in self._accepted
        }
        """(system id, message id) of the messages whose payload is decoded (`_decodes`)."""
        self._received: Counter[str] = Counter()
        self._sent: Counter[str] = Counter()
        self._foreign: Counter[int] = Counter()
        self._errors: Counter[str] = Counter()
        self._backlog: list[Event] = []  # results produced outside poll, returned by it
        self._lead_peer = settings.lead_system if LeadSample in reads else None
        """The lead's system if the lead is a peer of its own (None: its samples are not read,
        e.g. the lead comes from the range sensor: it is never pinned and never holds the link
        open, as a peer that is never needed would never prove itself)."""
        self._pins = _pins(settings, connection, self._lead_peer is not None)
        self._vehicle_senders = RecentAddresses(VEHICLE_SENDERS_KEPT)
        """Where the vehicle system spoke from (the pinned autopilot's address from its proof on)."""
        self.throttle_sent_at: float | None = None
        """When (link clock) the last throttle command left (None: never)."""

    @classmethod
    def open(
        cls,
        settings: MavlinkSettings,
        clock: Callable[[], float] = time.monotonic,
        limits: StateLimits = DEFAULT_LIMITS,
        reads: Collection[type] = SAMPLE_KINDS,
    ) -> VehicleLink:
        """Open the configured endpoint (MAVLink 2, signed if a key file is configured); samples
        beyond `limits` are reported invalid, and only the kinds in `reads` are decoded."""
        connection, datagram = open_connection(settings)
        return cls(settings, connection, datagram, clock, limits, reads)

    def close(self) -> None:
        """Close the connection (does not touch the throttle: release it first)."""
        self._conn.close()

    def __enter__(self) -> VehicleLink:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    @property
    def counters(self) -> LinkCounters:
        """Counts of received, sent, dropped and rejected traffic."""
        e = self._errors
        return LinkCounters(
            received=dict(self._received),
            sent=dict(self._sent),
            foreign=dict(self._foreign),
            ignored=dict(self._decoder.ignored),
            bad_data=e["bad_data"],
            signing_rejected=e["signing_rejected"],
            mavlink1_dropped=e["mavlink1"],
            unknown_messages=e["unknown"],
            invalid_samples=e["invalid"],
            stray_acks=e["stray_ack"],
            nonfinite_throttle=e["nonfinite_throttle"],
            receive_errors=e["receive"],
            send_errors=e["send"],
            strangers=e["stranger"] + getattr(self._conn, "strangers_dropped", 0),
            unsent=getattr(self._conn, "unsent", 0),
            peers_pinned=self._pins.pinned if self._pins else 0,
            peers_released=self._pins.released if self._pins else 0,
        )

    @property
    def peer(self) -> Address | None:
        """The autopilot's address this UDP link sends to (None: not proven yet, or not UDP)."""
        return self._pins.addresses["vehicle"] if self._pins else None

    @property
    def reads_strangers(self) -> bool:
        """Whether a UDP link still reads strangers' datagrams (within their budget): a peer it
        needs has not proven itself yet, or was released after silence."""
        return bool(getattr(self._conn, "open", False)) and self._pins is not None

    @property
    def local_address(self) -> tuple[str, int] | None:
        """The (host, port) a UDP link is bound to (the OS's choice for port 0); else None."""
        return getattr(self._conn, "local_address", None)

    @property
    def pending_intervals(self) -> int:
        """Rate requests not yet acknowledged (queued or in flight)."""
        return len(self._intervals)

    # ---- sending ---------------------------------------------------------------------

    def _send(self, msg: Any) -> bool:
        """Send one message; transport errors are counted, never raised. True if it left."""
        unsent = getattr(self._conn, "unsent", 0)
        try:
            wire.send(self._conn.mav, msg)
        except OSError as exc:
            self._errors["send"] += 1
            log.warning("MAVLink send of %s failed: %s", msg.get_type(), exc)
            return False
        if getattr(self._conn, "unsent", 0) != unsent:
            return False  # no autopilot proven yet: nowhere to send it
        self._sent[msg.get_type()] += 1
        return True

    @contextmanager
    def one_datagram(self) -> Iterator[None]:
        """Send what the block sends as one datagram when it ends (a UDP link; on other
        transports frames go out as they are sent). A lockstep step's throttle and its
        acknowledgement then wake the SITL once, not twice."""
        conn = self._conn
        if not isinstance(conn, PinnedUdp):
            yield
            return
        conn.hold()
        try:
            yield
        finally:
            try:
                conn.release()
            except OSError as exc:
                self._errors["send"] += 1
                log.warning("MAVLink send failed: %s", exc)

    def send_heartbeat(self, system_status: int = mavlink.MAV_STATE_ACTIVE) -> None:
        """Announce this onboard controller (type 18, autopilot 8); send at 1 Hz."""
        self._send(
            self._conn.mav.heartbeat_encode(
                mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, system_status
            )
        )

    def send_lockstep_ack(self, time_boot_ms: int) -> None:
        """Tell a lockstep SITL this step is done: SYSTEM_TIME at the vehicle time it acted on.

        time_unix_usec 0 (unknown) so that no autopilot takes it as a clock to set.
        """
        self._send(_SYSTEM_TIME(0, time_boot_ms))

    def send_throttle(self, throttle: float) -> None:
        """Command throttle in [-1, 1] (clipped; NaN/inf sends 0 and is counted)."""
        if not math.isfinite(throttle):
            self._errors["nonfinite_throttle"] += 1
            log.warning("non-finite throttle %r: sending 0", throttle)
        self._send_override(throttle)

    def release_throttle(self) -> None:
        """Stop overriding: hand throttle (and steering) back to the RC radio.

        For safety send_throttle(0) first; the autopilot would also drop the override by
        itself after RC_OVERRIDE_TIME.
        """
        self._send_override(None)

    def _send_override(self, throttle: float | None) -> None:
        """MANUAL_CONTROL or RC_CHANNELS_OVERRIDE carrying `throttle`, or releasing it (None)."""
        s = self._s
        if s.throttle_output == "manual_control":
            z = INT16_MAX if throttle is None else manual_control_z(throttle)
            steer = 0 if throttle is not None and s.steering == "neutral" else INT16_MAX
            # Rover reads only y (steering) and z (throttle); x and r are marked unused.
            msg = _MANUAL_CONTROL(s.vehicle_system, INT16_MAX, steer, z, INT16_MAX, 0)
        else:
            pwm = None if throttle is None else rc_pwm(throttle, s.rc_pwm_min, s.rc_pwm_trim, s.rc_pwm_max)
            msg = _RC_CHANNELS_OVERRIDE(
                s.vehicle_system, s.vehicle_component, *rc_override_channels(s.rc_throttle_channel, pwm)
            )
        if self._send(msg) and throttle is not None:
            self.throttle_sent_at = self._clock()

    def request_mode(self, custom_mode: int) -> None:
        """Ask the vehicle for ArduPilot Rover mode `custom_mode` (MAV_CMD_DO_SET_MODE); a
        refusal in its COMMAND_ACK is logged."""
        flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        self._send_command(mavlink.MAV_CMD_DO_SET_MODE, 0, flags, custom_mode)

    def _send_command(self, command: int, confirmation: int, *params: float) -> None:
        """A COMMAND_LONG to the vehicle's autopilot: `command` with its first params (the rest 0)."""
        padded = (*params, *(0,) * (7 - len(params)))
        self._send(
            self._conn.mav.command_long_encode(
                self._s.vehicle_system, self._s.vehicle_component, command, confirmation, *padded
            )
        )

    def request_intervals(self, rates: Mapping[int, float]) -> None:
        """Ask for message rates {message id: Hz}; sent and resent by `poll` until acked.

        Results come back from `poll` as IntervalResult events.
        """
        self._intervals.add(rates)
        self._backlog.extend(self._service_intervals())

    def _service_intervals(self) -> list[IntervalResult]:
        """Send the rate request that is due, if any; return any request given up on."""
        given_up, attempt = self._intervals.tick(self._clock())
        if attempt is not None:
            command = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
            self._send_command(command, attempt.confirmation, attempt.message_id, attempt.interval_us)
        if given_up is not None:
            log.warning(
                "no COMMAND_ACK for the rate of message %d after %d attempts",
                given_up.message_id,
                given_up.attempts,
            )
            return [given_up]
        return []

    # ---- receiving -------------------------------------------------------------------

    def poll(self, max_messages: int = 1000) -> list[Event]:
        """Decode everything that has arrived (up to max_messages) and resend due requests."""
        events, self._backlog = self._backlog, []
        for msg, sender in self._receive(max_messages):
            if not self._admit(msg, sender):
                self._errors["stranger"] += 1
                continue
            event = self._handle(msg)
            if event is not None:
                events.append(event)
        self._release_silent_peers()
        events.extend(self._service_intervals())
        return events

    def _release_silent_peers(self) -> None:
        """Release the peers silent for peer_release_timeout; judged after reading what has
        arrived, so that a service that stalled (SIGSTOP, a slow disk) does not release an
        autopilot whose datagrams are waiting in the socket."""
        if self._pins is None:
            return
        for name in self._pins.expire(self._clock()):
            log.warning(
                "MAVLink %s peer silent for %g s: released, waiting for it to prove itself again",
                name,
                self._pins.peer_release_timeout,
            )
            if name == "vehicle":
                self._decoder.forget_vehicle()

    def wait_readable(self, timeout: float, spin: float = 0.0) -> None:
        """Block up to `timeout` s until something can be read (returns early on data),
        polling without sleeping for the first `spin` s (spin_wait.select_readable)."""
        if timeout <= 0:
            return
        fd = self._conn.fd
        if spin > 0 and fd is not None:
            select_readable((fd,), timeout, spin)
        else:
            self._conn.select(timeout)

    def wait_heartbeat(self, timeout: float) -> VehicleStatus | None:
        """Block up to `timeout` s for the vehicle autopilot's heartbeat, sending ours at 1 Hz
        meanwhile (on udpout at once; on udpin once the autopilot has proven itself, as no
        one else is ever answered); other samples are dropped."""
        deadline = self._clock() + timeout
        next_heartbeat = self._clock()
        while True:
            status = next(
                (
                    e
                    for e in self.poll()
                    if isinstance(e, VehicleStatus) and e.system_id == self._s.vehicle_system
                ),
                None,
            )
            now = self._clock()
            if status is not None or now >= next_heartbeat:
                self.send_heartbeat()  # after the poll: a udpin link now knows the sender
                next_heartbeat = now + 1.0
            if status is not None or now >= deadline:
                return status
            self.wait_readable(min(0.05, deadline - now))

    def _admit(self, msg: Any, sender: Address | None) -> bool:
        """Whether a message comes from where its system may speak; pins a peer on its proof.

        From the autopilot's address: anything (the lead routed by it too). From the lead's
        own address: only the lead system. From a stranger: the vehicle autopilot's heartbeat
        pins the autopilot; once it is pinned, the lead system pins the lead's address. An
        address the vehicle system speaks from elsewhere is an autopilot, not the lead: it is
        never pinned as the lead, and a lead pinned there is released (red team: a returning
        autopilot that routes the lead, after a stranger took the vehicle).
        """
        pins = self._pins
        if pins is None or sender is None or msg.get_type() in ("BAD_DATA",):
            return True
        s, now, system, lead = self._s, self._clock(), msg.get_srcSystem(), self._lead_peer
        name = pins.name_of(sender)
        if name == "vehicle":
            pins.heard("vehicle", now)
            if lead is not None and system == lead and pins.unpinned("lead"):
                pins.pin("lead", sender, now)  # routed by the autopilot: no one else may claim it
            elif lead is not None and system == lead and pins.addresses["lead"] == sender:
                pins.heard("lead", now)
            return True
        if system == s.vehicle_system:
            self._vehicle_senders.note(sender)
            if name == "lead" and pins.release("lead"):
                _log_not_the_lead("released", sender)
                name = None  # a stranger now: it may prove itself the autopilot
        if name == "lead":
            pins.heard("lead", now)
            return system == lead
        if pins.unpinned("vehicle"):
            if msg.get_type() == "HEARTBEAT" and (system, msg.get_srcComponent()) == (
                s.vehicle_system,
                s.vehicle_component,
            ):
                pins.pin("vehicle", sender, now)
                log.info(  # every address its own line (numbers are masked in a repeat's kind)
                    "MAVLink autopilot %d proved itself at %s:%d",
                    system,
                    *sender,
                    extra={"repeat_key": f"autopilot {sender}"},
                )
                return True
            return False
        if lead is not None and system == lead and pins.unpinned("lead"):
            if sender in self._vehicle_senders:
                _log_not_the_lead("refused", sender)
                return False
            pins.pin("lead", sender, now)
            key = {"repeat_key": f"lead {sender}"}
            log.info("MAVLink lead %d heard at %s:%d", system, *sender, extra=key)
            return True
        return False

    def _receive(self, limit: int) -> list[tuple[Any, Address | None]]:
        """Parsed messages and their senders from what the transport has ready: at most
        `limit` reads (a flood of junk cannot hold the loop) and stopping once about `limit`
        messages are in."""
        messages: list[tuple[Any, Address | None]] = []
        for _ in range(limit):
            if len(messages) >= limit:
                break
            try:
                data = self._conn.recv(_READ_CHUNK)
            except OSError as exc:
                self._errors["receive"] += 1
                log.warning("MAVLink receive failed: %s", exc)
                break
            if not data:
                break
            sender = getattr(self._conn, "last_sender", None)
            messages.extend((msg, sender) for msg in self._parse(data))
        return messages

    def _parse(self, data: bytes) -> list[Any]:
        """Feed bytes to pymavlink's parser; on a datagram link a leftover partial frame is
        dropped so it cannot swallow the start of the next datagram, and the datagram's
        leading frames are taken by mavlink.wire (the same messages, faster; those nothing
        reads left undecoded)."""
        mav = self._conn.mav
        try:
            if self._datagram:
                messages = wire.parse_datagram(mav, data, self._decodes)
            else:
                messages = mav.parse_buffer(data) or []
        except Exception as exc:  # pymavlink raises on some malformed input even when robust
            log.debug("MAVLink parser rejected input: %s", exc)
            self._errors["bad_data"] += 1
            _reset_parser(mav)
            return []
        if self._datagram and mav.buf_len() > 0:
            self._errors["bad_data"] += 1
            _reset_parser(mav)
        return messages

    def _decodes(self, system: int, message_id: int) -> bool:
        """Whether a frame's payload is decoded (wire.parse_datagram's `decodes`): only if
        something reads its message from that system."""
        return (system, message_id) in self._decoded

    def _handle(self, msg: Any) -> Event | None:
        """Count and filter one parsed message; decode it if it is ours."""
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            reason = "signing_rejected" if _SIGNATURE_REASON in str(msg.reason) else "bad_data"
            self._errors[reason] += 1
            return None
        if mtype.startswith("UNKNOWN_"):  # pymavlink gives these no header (no system id)
            self._errors["unknown"] += 1
            return None
        system_id = msg.get_srcSystem()
        if system_id not in self._accepted:
            self._foreign[system_id] += 1
            return None
        if msg.get_msgbuf()[0] == mavlink.PROTOCOL_MARKER_V1:
            self._errors["mavlink1"] += 1
            return None
        self._received[mtype] += 1
        if mtype == "COMMAND_ACK":
            return self._command_ack(msg)
        try:
            event = self._decoder.decode(msg)
        except Exception as exc:  # a decoder bug must not take the control loop down
            log.exception("decoding %s failed", mtype)
            event = Invalid(mtype, system_id, f"decoder error: {exc}")
        if isinstance(event, Invalid):
            self._errors["invalid"] += 1
        return event

    def _command_ack(self, msg: Any) -> IntervalResult | None:
        """Settle the rate request in flight with the vehicle's COMMAND_ACK (a mode change's
        is logged if refused)."""
        result = None
        from_vehicle = msg.get_srcSystem() == self._s.vehicle_system
        if from_vehicle and msg.command == mavlink.MAV_CMD_DO_SET_MODE:
            if msg.result != mavlink.MAV_RESULT_ACCEPTED:
                log.warning("vehicle refused the mode change (result %d)", msg.result)
            return None
        if from_vehicle and msg.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._intervals.acknowledge(msg.result, self._clock())
        if result is None and msg.result != mavlink.MAV_RESULT_IN_PROGRESS:
            self._errors["stray_ack"] += 1
        return result


def _pins(settings: MavlinkSettings, connection: Any, lead_peer: bool) -> PeerPins | None:
    """The autopilot's (and, with `lead_peer`, the lead's) address on a PinnedUdp link; None on
    other transports."""
    if not isinstance(connection, PinnedUdp):
        return None
    fixed: dict[str, Address | None] = {"vehicle": resolve_address(settings.autopilot_address)}
    if lead_peer:
        fixed["lead"] = resolve_address(settings.lead_address)
    return PeerPins(connection, "vehicle", fixed, settings.peer_release_timeout)


def _log_not_the_lead(action: str, sender: Address) -> None:
    """Say that the lead was `action` at `sender` because the vehicle system speaks from there
    (every address its own line, as the pins' lines)."""
    log.warning(
        "MAVLink lead %s at %s:%d: the vehicle's system speaks from there, an autopilot is not the lead",
        action,
        *sender,
        extra={"repeat_key": f"not the lead {action} {sender}"},
    )


def _reset_parser(mav: Any) -> None:
    """Empty pymavlink's parse buffer (its fields, as pymavlink 2.4 names them)."""
    mav.buf = bytearray()
    mav.buf_index = 0
    mav.expected_length = mavlink.HEADER_LEN_V1 + 2
    mav.have_prefix_error = False
