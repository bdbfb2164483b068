"""Settings of the MAVLink edge: endpoint, identities, lead source, throttle output, heading.

Every check names its key, so a `[mavlink]` table loaded with `smlc_rover.settings.from_mapping`
reports e.g. `mavlink.rc_throttle_channel: must be in 1..18`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Literal

from smlc_rover.mavlink.pinning import parse_address
from smlc_rover.settings import ConfigError, require, require_in

ThrottleOutput = Literal["manual_control", "rc_override"]
Steering = Literal["neutral", "pilot"]


@dataclass(frozen=True, slots=True)
class Endpoint:
    """A parsed connection string: transport kind, host or device, and port or baud rate."""

    kind: Literal["udpin", "udpout", "tcp", "tcpin", "serial"]
    address: str
    number: int

    @property
    def is_datagram(self) -> bool:
        """True for UDP, where every datagram carries whole frames (a partial frame is garbage)."""
        return self.kind in ("udpin", "udpout")

    @property
    def device(self) -> str:
        """The device string pymavlink's `mavlink_connection` expects."""
        if self.kind == "serial":
            return self.address
        return f"{self.kind}:{self.address}:{self.number}"


_SOCKET_KINDS = {
    "udpin": "udpin",
    "udp": "udpin",
    "udpout": "udpout",
    "tcp": "tcp",
    "tcpin": "tcpin",
}
_DEFAULT_BAUD = 115200


def parse_endpoint(text: str) -> Endpoint:
    """Parse `udpin:HOST:PORT`, `udpout:HOST:PORT`, `tcp:HOST:PORT`, `tcpin:HOST:PORT` or
    `serial:DEVICE[:BAUD]` (`udp:` is `udpin:`); raise ValueError saying what is wrong."""
    kind, sep, rest = text.partition(":")
    if not sep or not rest:
        raise ValueError(f"{text!r} is not KIND:ADDRESS (udpin, udpout, tcp, tcpin or serial)")
    if kind == "serial":
        device, baud_sep, baud = rest.rpartition(":")
        if not baud_sep or not baud.isdigit():
            device, baud = rest, str(_DEFAULT_BAUD)
        if not device:
            raise ValueError(f"{text!r}: serial needs a device, e.g. serial:/dev/ttyACM0:115200")
        return Endpoint("serial", device, _positive_int(baud, text, "baud rate"))
    if kind not in _SOCKET_KINDS:
        raise ValueError(f"{text!r}: unknown kind {kind!r} (udpin, udpout, tcp, tcpin or serial)")
    host, port_sep, port = rest.rpartition(":")
    if not port_sep or not host:
        raise ValueError(f"{text!r}: expected {kind}:HOST:PORT")
    listening = kind in ("udpin", "tcpin")
    number = 0 if listening and port == "0" else _positive_int(port, text, "port")  # 0: OS's pick
    if number > 65535:
        raise ValueError(f"{text!r}: port {number} is above 65535")
    return Endpoint(_SOCKET_KINDS[kind], host, number)  # type: ignore[arg-type]


def _positive_int(digits: str, text: str, what: str) -> int:
    """An integer > 0 from `digits`, or a ValueError naming `what` in `text`."""
    if not digits.isdigit() or int(digits) == 0:
        raise ValueError(f"{text!r}: {what} {digits!r} is not a positive integer")
    return int(digits)


def _require_id(value: int | None, key: str, low: int = 1) -> None:
    """Check an optional MAVLink system/component id is in low..255."""
    if value is not None:
        require(low <= value <= 255, key, f"must be in {low}..255, got {value}")


@dataclass(frozen=True, slots=True)
class MavlinkSettings:
    """How the service talks to the autopilot and where the lead comes from.

    source_system must equal the autopilot's GCS id (SYSID_MYGCS, MAV_GCS_SYSID on
    recent ArduPilot; default 255): ArduPilot drops MANUAL_CONTROL and RC_CHANNELS_OVERRIDE
    from any other id. track_heading_deg fixes the track direction (degrees from north);
    unset, positions and velocities are projected on the vehicle's ATTITUDE yaw.
    origin_lat_deg/origin_lon_deg place global lead positions in the vehicle's local frame;
    unset, the vehicle's GPS_GLOBAL_ORIGIN (its EKF origin) is used.

    On UDP the link talks to one autopilot address: autopilot_address (HOST:PORT) if set,
    else the first sender of a valid heartbeat from vehicle_system/vehicle_component; the
    lead's data come through it or from lead_address (else the first sender of the lead
    system once the autopilot is known, never an address the vehicle system speaks from).
    Everything else is dropped and counted. A proven
    (not configured) peer silent for peer_release_timeout s is released so that a
    restarted one is found again (0: never; 1..3600 s otherwise).

    The plausibility limits of the vehicle's state are the `[limits]` table's
    (smlc_rover.core.types.StateLimits); `MOVED` says so to a config that sets them here.
    """

    MOVED: ClassVar[dict[str, str]] = {
        key: f"limits.{key}" for key in ("max_speed", "max_accel", "max_position", "max_yaw_rate_deg")
    }
    endpoint: str = "udpin:127.0.0.1:14551"
    source_system: int = 255
    source_component: int = 191
    vehicle_system: int = 1
    vehicle_component: int = 1
    lead_system: int | None = None
    signing_key_file: str | None = None
    throttle_output: ThrottleOutput = "manual_control"
    steering: Steering = "neutral"
    rc_throttle_channel: int = 3
    rc_pwm_min: int = 1000
    rc_pwm_trim: int = 1500
    rc_pwm_max: int = 2000
    track_heading_deg: float | None = None
    heading_max_age: float = 0.5
    range_sensor_id: int | None = None
    origin_lat_deg: float | None = None
    origin_lon_deg: float | None = None
    command_timeout: float = 0.5
    command_retries: int = 5
    autopilot_address: str | None = None
    lead_address: str | None = None
    peer_release_timeout: float = 10.0

    def __post_init__(self) -> None:
        try:
            parse_endpoint(self.endpoint)
        except ValueError as exc:
            raise ConfigError(f"endpoint: {exc}") from None
        _require_id(self.source_system, "source_system")
        _require_id(self.source_component, "source_component", low=0)
        _require_id(self.vehicle_system, "vehicle_system")
        _require_id(self.vehicle_component, "vehicle_component", low=0)
        _require_id(self.lead_system, "lead_system")
        require(
            self.vehicle_system != self.source_system,
            "vehicle_system",
            f"must differ from source_system ({self.source_system})",
        )
        require(
            self.lead_system not in (self.vehicle_system, self.source_system),
            "lead_system",
            "must differ from vehicle_system and source_system",
        )
        require(
            self.signing_key_file is None or self.signing_key_file != "",
            "signing_key_file",
            "must be a path (leave it out to disable signing)",
        )
        require(
            1 <= self.rc_throttle_channel <= 18,
            "rc_throttle_channel",
            f"must be in 1..18, got {self.rc_throttle_channel}",
        )
        require(
            800 <= self.rc_pwm_min < self.rc_pwm_trim < self.rc_pwm_max <= 2200,
            "rc_pwm_trim",
            "need 800 <= rc_pwm_min < rc_pwm_trim < rc_pwm_max <= 2200 "
            f"(got {self.rc_pwm_min}, {self.rc_pwm_trim}, {self.rc_pwm_max})",
        )
        require(
            self.track_heading_deg is None or math.isfinite(self.track_heading_deg),
            "track_heading_deg",
            "must be finite",
        )
        _require_id(self.range_sensor_id, "range_sensor_id", low=0)
        require(
            (self.origin_lat_deg is None) == (self.origin_lon_deg is None),
            "origin_lat_deg",
            "set origin_lat_deg and origin_lon_deg together, or neither",
        )
        require(
            self.origin_lat_deg is None or abs(self.origin_lat_deg) <= 90,
            "origin_lat_deg",
            "must be within -90..90",
        )
        require(
            self.origin_lon_deg is None or abs(self.origin_lon_deg) <= 180,
            "origin_lon_deg",
            "must be within -180..180",
        )
        require_in(self.heading_max_age, "heading_max_age", 0.001, 60.0, "s")
        require_in(self.command_timeout, "command_timeout", 0.01, 60.0, "s")
        require_in(self.command_retries, "command_retries", 0, 100)
        for key in ("autopilot_address", "lead_address"):
            text = getattr(self, key)
            if text is not None:
                try:
                    parse_address(text)
                except ValueError as exc:
                    raise ConfigError(f"{key}: {exc}") from None
        require(
            self.peer_release_timeout == 0 or 1.0 <= self.peer_release_timeout <= 3600.0,
            "peer_release_timeout",
            f"must be 0 (never) or in 1..3600 s, got {self.peer_release_timeout}",
        )

    @property
    def parsed_endpoint(self) -> Endpoint:
        """The endpoint string, parsed (validated at construction)."""
        return parse_endpoint(self.endpoint)
