"""Helpers of the service tests: a scripted autopilot peer over real UDP, and the service in a thread."""

from __future__ import annotations

import math
import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

import smlc_rover  # noqa: F401  (first: MAVLINK20=1 before pymavlink.mavutil is imported)

# isort: split
from pymavlink import mavutil

from smlc_rover.ports import free_port
from smlc_rover.service.config import ServiceConfig, load_service_config
from smlc_rover.service.loop import ControlService
from smlc_rover.telemetry import TelemetrySubscriber
from smlc_rover.telemetry.zconfig import consumer_config, peer_config
from smlc_rover.world.disturbance import Disturbance
from smlc_rover.world.plant import LongitudinalVehicle, VehicleParams

mavlink = mavutil.mavlink
VEHICLE_ID = "testrover"
U_MAX = 18.0


@dataclass
class Faults:
    """What the scripted vehicle withholds or corrupts right now (set from the test)."""

    silent: bool = False
    no_lead: bool = False
    nan_position: bool = False
    armed: bool = True
    mode: int = 0
    yaw: float = 0.0  # a spoofed heading [rad]
    lead_offset: float = 0.0  # a spoofed lead position offset [m]
    vehicle_type: int = mavutil.mavlink.MAV_TYPE_GROUND_ROVER  # the heartbeat's MAV_TYPE
    refused_rates: frozenset[int] = frozenset()  # message ids whose rate requests are refused


@dataclass
class Command:
    """A MANUAL_CONTROL the vehicle received: when (monotonic) and its throttle z."""

    at: float
    z: int


@dataclass
class ScriptedVehicle:
    """The autopilot (sysid 1) and a lead (sysid 2) over UDP to the service's udpin port.

    The vehicle is the paper's plant driven by the throttle it receives; the lead drives
    at 1.5 m/s from 2.5 m ahead (the equilibrium gap). State goes out at `rate` Hz with time_boot_ms.
    """

    port: int
    rate: float = 100.0
    uptime_ms: int = 0
    """The autopilot's uptime when it starts: its time_boot_ms (uint32) wraps 2**32 ms after
    boot, its HIGHRES_IMU time_usec (uint64) does not, as ArduPilot's (millis(), micros64())."""
    faults: Faults = field(default_factory=Faults)
    commands: list[Command] = field(default_factory=list)
    rates_requested: list[int] = field(default_factory=list)  # message ids, in order

    def __post_init__(self) -> None:
        self.vehicle = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{self.port}", source_system=1, source_component=1
        )
        self.lead = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{self.port}", source_system=2, source_component=1
        )
        self.plant = LongitudinalVehicle(VehicleParams(), (0.0, 1.5, 0.0))
        self.throttle = 0.0
        self.last_sent_at = math.nan
        self.states_sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> ScriptedVehicle:
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.vehicle.close()
        self.lead.close()

    def _run(self) -> None:
        dt, k = 1.0 / self.rate, 0
        next_at = time.monotonic()
        while not self._stop.is_set():
            self._receive()
            t = k * dt
            if not self.faults.silent:
                self._send_state(k, t)
                self.last_sent_at = time.monotonic()
                self.states_sent += 1
            self.plant.advance(self.throttle * U_MAX, t, dt, Disturbance(), 2)
            k += 1
            next_at += dt
            self._stop.wait(max(0.0, next_at - time.monotonic()))

    def _send_state(self, k: int, t: float) -> None:
        lead_ms = int(round(t * 1000))
        boot_ms = self.uptime_ms + lead_ms
        mav, ms = self.vehicle.mav, boot_ms % 2**32
        f = self.faults
        if k % 20 == 0:
            base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
                mavlink.MAV_MODE_FLAG_SAFETY_ARMED if f.armed else 0
            )
            mav.heartbeat_send(
                f.vehicle_type,
                mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                base,
                f.mode,
                mavlink.MAV_STATE_ACTIVE,
            )
        x, v, a = self.plant.state
        mav.attitude_send(ms, 0.0, 0.0, f.yaw, 0.0, 0.0, 0.0)
        mav.highres_imu_send(boot_ms * 1000, a, 0.0, -9.81, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0b111, 0)
        if not f.no_lead:
            lead_x = 2.5 + 1.5 * t + f.lead_offset
            self.lead.mav.local_position_ned_send(lead_ms, lead_x, 0.0, 0.0, 1.5, 0.0, 0.0)
        mav.local_position_ned_send(ms, math.nan if f.nan_position else x, 0.0, 0.0, v, 0.0, 0.0)

    def _receive(self) -> None:
        while (msg := self.vehicle.recv_msg()) is not None:
            if msg.get_type() == "MANUAL_CONTROL":  # INT16_MAX releases: no override, 0
                self.throttle = 0.0 if msg.z == 0x7FFF else msg.z / 1000.0
                self.commands.append(Command(time.monotonic(), msg.z))
            elif msg.get_type() == "COMMAND_LONG" and msg.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
                message_id = int(msg.param1)
                self.rates_requested.append(message_id)
                refused = message_id in self.faults.refused_rates
                result = mavlink.MAV_RESULT_FAILED if refused else mavlink.MAV_RESULT_ACCEPTED
                self.vehicle.mav.command_ack_send(msg.command, result)

    def wait_states(self, count: int, timeout: float = 5.0) -> bool:
        """Wait until `count` more state periods have gone out (time for the service to act)."""
        target = self.states_sent + count
        return wait_for(lambda: self.states_sent >= target, timeout)

    def commands_since(self, at: float) -> list[Command]:
        """Commands received at or after monotonic time `at`."""
        return [c for c in list(self.commands) if c.at >= at]


def wait_for(condition, timeout: float, step: float = 0.01) -> bool:
    """Poll `condition` until true or `timeout` s passed."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(step)
    return condition()


def service_config(port: int, *overrides: str) -> ServiceConfig:
    """The service's defaults on a loopback port, with the test's vehicle id."""
    return load_service_config(
        None, [f'mavlink.endpoint="udpin:127.0.0.1:{port}"', f"telemetry.vehicle_id={VEHICLE_ID}", *overrides]
    )


def bound_port(service: ControlService, timeout: float = 10.0) -> int:
    """The UDP port a service started on port 0 bound, once its link is open."""
    assert service.started.wait(timeout), "the service did not start"
    assert service.link is not None and service.link.local_address is not None
    return service.link.local_address[1]


@dataclass
class Rig:
    """A running service, its scripted vehicle, and a telemetry subscriber."""

    service: ControlService
    vehicle: ScriptedVehicle
    telemetry: TelemetrySubscriber
    thread: threading.Thread


@contextmanager
def running_service(*overrides: str, faults: Faults | None = None, uptime_ms: int = 0) -> Iterator[Rig]:
    """The service in a thread against a scripted vehicle (with `faults` from the start, up
    `uptime_ms` when it starts), with telemetry on loopback."""
    endpoint = f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    service = ControlService(service_config(0, *overrides), zenoh_config=peer_config(listen=(endpoint,)))
    thread = threading.Thread(target=service.run, daemon=True)
    thread.start()
    telemetry = TelemetrySubscriber(consumer_config((endpoint,)), vehicle=VEHICLE_ID)
    vehicle = ScriptedVehicle(bound_port(service), faults=faults or Faults(), uptime_ms=uptime_ms).start()
    try:
        yield Rig(service, vehicle, telemetry, thread)
    finally:
        service.stop()
        thread.join(timeout=5)
        vehicle.close()
        telemetry.close()


def transitions(rig: Rig) -> list[tuple[str, str]]:
    """(from, to) of every transition event received so far."""
    return [(e["from_state"], e["to_state"]) for e in rig.telemetry.events() if e["kind"] == "transition"]
