"""A minimal lockstep client: one period's state in, one MANUAL_CONTROL and its acknowledgement out.

The protocol (sitl.clock; docs/sitl.md, "Lockstep"): the endpoint sends a period's
batch, ending with the vehicle's LOCAL_POSITION_NED; the client answers with its
throttle command, then SYSTEM_TIME carrying that position's time_boot_ms; the endpoint
then steps and sends the next batch. Used by the benchmark and the tests, and a
template for controllers in other processes.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from typing import NamedTuple

from pymavlink import mavutil

from sitl.autopilot import MANUAL
from smlc_rover.mavlink import wire
from smlc_rover.mavlink.untyped import Message
from smlc_rover.spin_wait import select_readable, usable_spin

mavlink = mavutil.mavlink

_new_manual_control = wire.builder(mavlink.MAVLink_manual_control_message)
_new_system_time = wire.builder(mavlink.MAVLink_system_time_message)
"""The period's answer is framed from its values (wire.Fields), every field given."""

IGNORED = frozenset(
    getattr(mavlink, f"MAVLINK_MSG_ID_{name}")
    for name in ("SYS_STATUS", "SYSTEM_TIME", "GPS_GLOBAL_ORIGIN", "GLOBAL_POSITION_INT", "VFR_HUD")
)
"""Streamed message types the client never reads: left undecoded (3 of a period's 8 frames)."""
SPIN_US = 200.0
"""How long the client polls for the next batch before it sleeps [us] (smlc_rover.spin_wait):
the endpoint answers an acknowledgement within about a hundred microseconds."""


def _reads(_system: int, msgid: int) -> bool:
    """Whether the client reads a message (wire.parse_datagram's `decodes`): all but IGNORED."""
    return msgid not in IGNORED


class PeriodState(NamedTuple):
    """What the client measured in one period: time, ego (x, v, a), lead (x, v) and range [m].

    lead and range are None when their messages were withheld (sensor dropout). A named
    tuple: one is built every period, at a fraction of a frozen dataclass's cost.
    """

    t: float
    ego: tuple[float, float, float]
    lead: tuple[float, float] | None
    range: float | None


def _along(msg: Message, heading: float) -> tuple[float, float]:
    """Position and speed of a LOCAL_POSITION_NED projected on the track heading [rad]."""
    c, s = math.cos(heading), math.sin(heading)
    return msg.x * c + msg.y * s, msg.vx * c + msg.vy * s


class LockstepClient:
    """Drives a lockstep endpoint over one pymavlink connection as the GCS system id."""

    def __init__(
        self,
        url: str,
        sysid: int = 255,
        compid: int = 190,
        vehicle: int = 1,
        lead: int = 2,
        timeout: float = 5.0,
        spin_us: float = SPIN_US,
    ) -> None:
        """spin_us: how long a wait polls before it sleeps (off when only one CPU is usable)."""
        self.conn = mavutil.mavlink_connection(url, source_system=sysid, source_component=compid)
        self.vehicle, self.lead, self.timeout = vehicle, lead, timeout
        self.spin = usable_spin(spin_us / 1e6)
        self._latest: dict[tuple[int, str], Message] = {}
        self._inbox: deque[Message] = deque()
        """Messages parsed from a datagram and not looked at yet."""
        self._answered_ms = -1

    def _receive(self, until: Callable[[Message], bool]) -> Message:
        """Keep the latest message of each (system, type) until `until` accepts one."""
        deadline = time.monotonic() + self.timeout
        while True:
            if not self._inbox:
                # A datagram at a time, parsed whole (recv_msg reads once per message). Wait
                # first: the endpoint's batch is rarely there yet when the client asks.
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError("no answer from the lockstep endpoint")
                select_readable([self.conn.fd], left, self.spin)
                data = self.conn.recv()
                if not data:
                    continue
                if self.conn.first_byte:  # answer in the endpoint's MAVLink version
                    self.conn.auto_mavlink_version(data)
                messages = wire.parse_datagram(self.conn.mav, data, _reads)
                self._inbox.extend(m for m in messages if type(m) is not wire.Undecoded)
                continue
            msg = self._inbox.popleft()
            self._latest[(msg.get_srcSystem(), msg.get_type())] = msg
            if until(msg):
                return msg

    def connect(self) -> None:
        """Announce ourselves (the endpoint starts on the first message heard) and wait for it."""
        self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        self._receive(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == self.vehicle)

    def command(self, command: int, *params: float) -> int:
        """Send COMMAND_LONG to the vehicle and return the MAV_RESULT of its COMMAND_ACK."""
        p = (list(params) + [0.0] * 7)[:7]
        self.conn.mav.command_long_send(self.vehicle, 1, command, 0, *p)
        ack = self._receive(lambda m: m.get_type() == "COMMAND_ACK" and m.command == command)
        return ack.result

    def arm_manual(self) -> None:
        """Switch to MANUAL and arm, failing loudly if the vehicle refuses."""
        for cmd, params in (
            (mavlink.MAV_CMD_DO_SET_MODE, (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MANUAL)),
            (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,)),
        ):
            result = self.command(cmd, *params)
            if result != mavlink.MAV_RESULT_ACCEPTED:
                raise RuntimeError(f"command {cmd} refused with result {result}")

    def next_period(self) -> PeriodState:
        """Wait for the next period's batch (a newer vehicle LOCAL_POSITION_NED) and read it."""

        def ends_batch(m: Message) -> bool:
            return (
                m.get_type() == "LOCAL_POSITION_NED"
                and m.get_srcSystem() == self.vehicle
                and m.time_boot_ms > self._answered_ms
            )

        lpn = self._latest.get((self.vehicle, "LOCAL_POSITION_NED"))
        if lpn is None or not ends_batch(lpn):
            lpn = self._receive(ends_batch)
        ms = lpn.time_boot_ms
        self._answered_ms = ms
        att = self._latest.get((self.vehicle, "ATTITUDE"))
        heading = att.yaw if att is not None else 0.0
        imu = self._latest.get((self.vehicle, "HIGHRES_IMU"))
        lead_msg = self._latest.get((self.lead, "LOCAL_POSITION_NED"))
        rng = self._latest.get((self.vehicle, "DISTANCE_SENSOR"))
        x, v = _along(lpn, heading)
        return PeriodState(
            t=ms / 1000.0,
            ego=(x, v, imu.xacc if imu is not None and imu.time_usec == ms * 1000 else math.nan),
            lead=_along(lead_msg, heading) if lead_msg and lead_msg.time_boot_ms == ms else None,
            range=rng.current_distance / 100.0 if rng and rng.time_boot_ms == ms else None,
        )

    def _throttle_message(self, throttle: float) -> Message:
        z = round(max(-1.0, min(1.0, throttle)) * 1000.0)
        return _new_manual_control(self.vehicle, 0, 0, z, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)

    def _acknowledgement(self) -> Message:
        return _new_system_time(0, self._answered_ms)

    def send_throttle(self, throttle: float) -> None:
        """The period's command: MANUAL_CONTROL with z = throttle * 1000."""
        wire.send(self.conn.mav, self._throttle_message(throttle))

    def acknowledge(self) -> None:
        """End the period: SYSTEM_TIME with the time_boot_ms of the position just answered."""
        wire.send(self.conn.mav, self._acknowledgement())

    def answer(self, throttle: float) -> None:
        """send_throttle then acknowledge, in one datagram: the endpoint wakes once a period."""
        mav = self.conn.mav
        self.conn.write(
            wire.frame(mav, self._throttle_message(throttle)) + wire.frame(mav, self._acknowledgement())
        )

    def run(self, controller: Callable[[PeriodState], float], duration: float) -> list[PeriodState]:
        """Answer every period with controller(state) until `duration` s; return the states."""
        states = []
        while True:
            state = self.next_period()
            states.append(state)
            if state.t >= duration - 1e-9:
                return states
            self.answer(controller(state))

    def close(self) -> None:
        """Close the connection."""
        self.conn.close()
