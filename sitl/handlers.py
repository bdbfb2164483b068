"""Incoming MAVLink: screening (bad frames, foreign senders, wrong targets) and the handlers.

Screening, in order: parser rejects and unknown ids are counted by cause; on a UDP link
whose peer is known (the first sender of a valid message from SYSID_MYGCS), anything from
another address is dropped, counted by the link and never answered; with
SYSID_ENFORCE, anything not from SYSID_MYGCS is counted `foreign`; a message for
another system is counted `not_for_us`. Throttle (MANUAL_CONTROL, RC_CHANNELS_OVERRIDE)
is taken only from SYSID_MYGCS whatever SYSID_ENFORCE says, as ArduPilot does.
Broadcast (target 0) messages are answered by the vehicle only. SYSTEM_TIME from
SYSID_MYGCS is the lockstep acknowledgement (sitl.clock).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

from sitl.autopilot import manual_z_to_throttle, pwm_to_throttle
from sitl.counters import classify_bad
from sitl.links import Link
from sitl.mavlink_out import Message, mavlink
from sitl.system import CommandContext, EmulatedSystem
from smlc_rover.settings import ConfigError

if TYPE_CHECKING:
    from sitl.counters import InputCounters

INT16_MAX, UINT16_MAX = 2**15 - 1, 2**16 - 1
FTP_NAK, FTP_UNKNOWN_COMMAND = 129, 7
Handler = Callable[[Link, EmulatedSystem, Message], None]


@dataclass
class InputPolicy:
    """Who may command the vehicle and where the throttle is: live, bound to parameters."""

    gcs_sysid: int
    sysid_enforce: bool
    throttle_channel: int


def rc_throttle(msg: Message, channel: int) -> tuple[bool, float | None]:
    """(present, throttle) of RC_CHANNELS_OVERRIDE's throttle channel; throttle None: released.

    Channels 1-8: UINT16_MAX ignores the field, 0 releases it. Channels 9-18: 0 and
    UINT16_MAX ignore it, UINT16_MAX - 1 releases it (MAVLink spec, ArduPilot).
    """
    raw = getattr(msg, f"chan{channel}_raw")
    if raw == UINT16_MAX or (channel > 8 and raw == 0):
        return False, None
    if raw == 0 or (channel > 8 and raw == UINT16_MAX - 1):
        return True, None
    return True, pwm_to_throttle(raw)


class HandlerContext(CommandContext, Protocol):
    """What the handlers use of the running endpoint besides a command's context: replies,
    STATUSTEXT and the lockstep acknowledgement."""

    def send(self, system: EmulatedSystem, msg: Message, link: Link | None = None) -> None: ...

    def statustext(self, text: str, severity: int = ...) -> None: ...

    def acknowledge(self, link: Link, time_boot_ms: int) -> None: ...


class Handlers:
    """Screens every incoming message and runs its handler on the addressed system.

    `systems` are the emulated systems (lead only, `vehicle` is None); `counters` count what
    is turned away.
    """

    def __init__(
        self,
        ctx: HandlerContext,
        policy: InputPolicy,
        counters: InputCounters,
        systems: Sequence[EmulatedSystem],
        vehicle: EmulatedSystem | None,
    ) -> None:
        self.ctx = ctx
        self.policy = policy
        self.counters = counters
        self.systems = systems
        self.vehicle = vehicle
        self.gcs_heard = False
        """Whether a valid message from SYSID_MYGCS has arrived (lockstep starts on it)."""
        self._table: dict[str, Handler] = {
            "PARAM_REQUEST_LIST": self._param_list,
            "PARAM_REQUEST_READ": self._param_read,
            "PARAM_SET": self._param_set,
            "COMMAND_LONG": self._command_long,
            "COMMAND_INT": self._command_int,
            "SET_MODE": self._set_mode,
            "MISSION_REQUEST_LIST": self._mission_request_list,
            "MISSION_COUNT": self._mission_upload,
            "MISSION_CLEAR_ALL": self._mission_clear,
            "TIMESYNC": self._timesync,
            "MANUAL_CONTROL": self._manual_control,
            "RC_CHANNELS_OVERRIDE": self._rc_override,
            "FILE_TRANSFER_PROTOCOL": self._ftp,
            "SYSTEM_TIME": self._system_time,
        }

    def _count(self, cause: str) -> None:
        setattr(self.counters, cause, getattr(self.counters, cause) + 1)

    def _addressee(self, msg: Message) -> EmulatedSystem | None:
        """The system a message is for: its target_system, the vehicle for broadcast or none.

        With no emulated vehicle (the lead beside a real autopilot) broadcasts are the
        autopilot's to answer.
        """
        target = getattr(msg, "target_system", getattr(msg, "target", 0))
        for system in self.systems:
            if target == system.sysid:
                return system
        return self.vehicle if target == 0 else None

    def handle(self, link: Link, msg: Message) -> None:
        """Screen one message and handle it; nothing here raises on bad input."""
        kind = msg.get_type()
        if kind == "BAD_DATA" or kind.startswith("UNKNOWN_"):
            self._count(classify_bad(msg))
            return
        source = msg.get_srcSystem()
        if not link.admit(msg, self._proves(source)):
            return  # a stranger on a link whose peer is known: counted by the link, unanswered
        from_gcs = source == self.policy.gcs_sysid
        self.gcs_heard = self.gcs_heard or from_gcs
        if self.policy.sysid_enforce and not from_gcs:
            self._count("foreign")
            return
        system = self._addressee(msg)
        if system is None:
            self._count("not_for_us")
            return
        handler = self._table.get(kind)
        if handler is not None:
            handler(link, system, msg)

    def _proves(self, source: int) -> bool:
        """Whether a valid message from system `source` may make its sender the link's peer:
        from SYSID_MYGCS (any system without SYSID_ENFORCE); lead only, the autopilot beside
        it (any system)."""
        return source == self.policy.gcs_sysid or not self.policy.sysid_enforce or self.vehicle is None

    def _reply(self, link: Link, system: EmulatedSystem, msg: Message) -> None:
        self.ctx.send(system, msg, link)

    def _param_value(self, system: EmulatedSystem, index: int) -> Message:
        param = system.params.at(index)
        kind = mavlink.MAV_PARAM_TYPE_INT32 if param.integer else mavlink.MAV_PARAM_TYPE_REAL32
        return mavlink.MAVLink_param_value_message(
            param.name.encode(), param.get(), kind, len(system.params), index
        )

    def _param_list(self, link: Link, system: EmulatedSystem, msg: Message) -> None:
        for i in range(len(system.params)):
            self._reply(link, system, self._param_value(system, i))

    def _param_read(self, link: Link, system: EmulatedSystem, msg: Message) -> None:
        index = msg.param_index if msg.param_index >= 0 else system.params.index(msg.param_id)
        if index is not None and index < len(system.params):
            self._reply(link, system, self._param_value(system, index))

    def _param_set(self, link: Link, system: EmulatedSystem, msg: Message) -> None:
        """Set and broadcast the new value; a refused value is answered with the current one."""
        index = system.params.index(msg.param_id)
        try:
            system.params.set(msg.param_id, msg.param_value)
        except ConfigError as exc:
            self.ctx.statustext(str(exc), mavlink.MAV_SEVERITY_WARNING)
            if index is not None:
                self._reply(link, system, self._param_value(system, index))
            return
        assert index is not None  # set() refuses a name it does not know
        self.ctx.send(system, self._param_value(system, index))

    def _command(self, link: Link, system: EmulatedSystem, msg: Message, params: tuple) -> None:
        """Run a command and acknowledge it (UNSUPPORTED when the system lacks it)."""
        command = system.commands.get(msg.command)
        try:
            result, follow = (
                command(self.ctx, system, params) if command else (mavlink.MAV_RESULT_UNSUPPORTED, [])
            )
        except (ValueError, OverflowError):  # NaN or infinite where a number is needed
            self._count("malformed")
            result, follow = mavlink.MAV_RESULT_DENIED, []
        self._ack(link, system, msg, msg.command, result)
        for reply in follow:
            self._reply(link, system, reply)

    def _ack(self, link: Link, system: EmulatedSystem, msg: Message, command: int, result: int) -> None:
        ack = mavlink.MAVLink_command_ack_message(
            command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
        )
        self._reply(link, system, ack)

    def _command_long(self, link: Link, system: EmulatedSystem, msg: Message) -> None:
        params = tuple(getattr(msg, f"param{i}") for i in range(1, 8))
        self._command(link, system, msg, params)

    def _command_int(self, link: Link, system: EmulatedSystem, msg: Message) -> None:
        params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        self._command(link, system, msg, params)

    def _set_mode(self, link: Link, system: EmulatedSystem, msg: Message) -> None:
        """SET_MODE, acknowledged with the message id as ArduPilot does."""
        if system is self.vehicle and self.ctx.autopilot.set_mode(msg.custom_mode):
            result = mavlink.MAV_RESULT_ACCEPTED
        else:
            result = mavlink.MAV_RESULT_FAILED
        self._ack(link, system, msg, mavlink.MAVLINK_MSG_ID_SET_MODE, result)

    def _mission_request_list(self, link: Link, system: EmulatedSystem, msg: Message) -> None:
        count = mavlink.MAVLink_mission_count_message(
            msg.get_srcSystem(), msg.get_srcComponent(), 0, msg.mission_type
        )
        self._reply(link, system, count)

    def _mission_ack(self, link: Link, system: EmulatedSystem, msg: Message, result: int) -> None:
        ack = mavlink.MAVLink_mission_ack_message(
            msg.get_srcSystem(), msg.get_srcComponent(), result, msg.mission_type
        )
        self._reply(link, system, ack)

    def _mission_upload(self, link: Link, system: EmulatedSystem, msg: Message) -> None:
        self._mission_ack(link, system, msg, mavlink.MAV_MISSION_UNSUPPORTED)

    def _mission_clear(self, link: Link, system: EmulatedSystem, msg: Message) -> None:
        self._mission_ack(link, system, msg, mavlink.MAV_MISSION_ACCEPTED)

    def _timesync(self, link: Link, system: EmulatedSystem, msg: Message) -> None:
        """Answer a TIMESYNC request (tc1 == 0) with simulation time in ns."""
        if msg.tc1 == 0:
            reply = mavlink.MAVLink_timesync_message(round(self.ctx.t * 1e9), msg.ts1)
            self._reply(link, system, reply)

    def _ftp(self, link: Link, system: EmulatedSystem, msg: Message) -> None:
        """MAVLink FTP is not emulated: NAK every request so ground stations fall back at once."""
        request = bytes(msg.payload)
        seq = (request[0] | request[1] << 8) + 1
        nak = bytes([seq & 0xFF, seq >> 8 & 0xFF, request[2], FTP_NAK, 1, request[3], 0, 0])
        payload = list(nak + bytes(4) + bytes([FTP_UNKNOWN_COMMAND])) + [0] * 238
        self._reply(
            link,
            system,
            mavlink.MAVLink_file_transfer_protocol_message(
                0, msg.get_srcSystem(), msg.get_srcComponent(), payload
            ),
        )

    def _throttle_source_ok(self, system: EmulatedSystem, msg: Message) -> bool:
        """Throttle only for the vehicle, only from the GCS id; counts what it turns away."""
        if system is not self.vehicle:
            self._count("not_for_us")
            return False
        if msg.get_srcSystem() != self.policy.gcs_sysid:
            self._count("foreign")
            return False
        return True

    def _throttle(self, throttle: float | None) -> None:
        """Offer a throttle override to the autopilot."""
        if not self.ctx.autopilot.throttle_input(throttle, self.ctx.t):
            self._count("refused")

    def _system_time(self, link: Link, system: EmulatedSystem, msg: Message) -> None:
        """SYSTEM_TIME from the GCS id: the lockstep controller's clock reached time_boot_ms."""
        if msg.get_srcSystem() == self.policy.gcs_sysid:
            self.ctx.acknowledge(link, msg.time_boot_ms)

    def _manual_control(self, link: Link, system: EmulatedSystem, msg: Message) -> None:
        """MANUAL_CONTROL.z is the throttle; `target` must be the vehicle; INT16_MAX releases."""
        vehicle = self.vehicle
        if vehicle is None or msg.target != vehicle.sysid:
            self._count("not_for_us")
            return
        if self._throttle_source_ok(system, msg):
            self._throttle(None if msg.z == INT16_MAX else manual_z_to_throttle(msg.z))

    def _rc_override(self, link: Link, system: EmulatedSystem, msg: Message) -> None:
        """RC_CHANNELS_OVERRIDE of the throttle channel (RCMAP_THROTTLE)."""
        if not self._throttle_source_ok(system, msg):
            return
        present, throttle = rc_throttle(msg, self.policy.throttle_channel)
        if present:
            self._throttle(throttle)
