"""Decode pymavlink messages into the project's typed samples; pure (no sockets, no clocks).

Every sample carries the sending system's own boot clock (time_boot_ms / time_usec in
seconds): the vehicle's for ego samples, the lead system's for lead samples (two clocks
that must not be compared). The 64-bit stamps (time_usec, FOLLOW_TARGET's timestamp) are
reduced to time_boot_ms's 32-bit milliseconds (`BOOT_MS_WRAP`): one clock per sender, which
wraps every 49.7 days. Positions and speeds are along the track: the local NED
north/east components projected on the vehicle's heading (ATTITUDE yaw, or a fixed
configured track heading). Invalid values (NaN, inf, beyond the configured limits) are
returned as `Invalid`, never passed on.

Facts checked in ArduPilot's sources and the MAVLink definitions (common.xml):
- Rover custom_mode numbers MANUAL 0, ACRO 1, STEERING 3, HOLD 4, LOITER 5, FOLLOW 6,
  SIMPLE 7, AUTO 10, RTL 11, SMART_RTL 12, GUIDED 15, INITIALISING 16 (Rover/mode.h;
  DOCK 8 and CIRCLE 9 from the MODE1 values in Rover/Parameters.cpp); the heartbeat sets
  MAV_MODE_FLAG_SAFETY_ARMED when armed (GCS_MAVLINK_Rover::base_mode in
  Rover/GCS_MAVLink_Rover.cpp).
- DISTANCE_SENSOR: distances in cm, time_boot_ms stamped when sent, min/max from the
  RNGFNDn_MIN/MAX parameters, orientation MAV_SENSOR_ROTATION_NONE (0) = forward,
  signal_quality 0 unknown / 1 invalid / 100 perfect (GCS_MAVLINK::send_distance_sensor,
  libraries/GCS_MAVLink/GCS_Common.cpp). A reading above max or below min is
  OutOfRangeHigh/Low, a reading equal to a limit is Good
  (AP_RangeFinder_Backend::update_status, libraries/AP_RangeFinder).
- SCALED_IMU acceleration in mG, HIGHRES_IMU in m/s^2, both in the body frame
  (common.xml); HIGHRES_IMU is only compiled into ArduPilot on boards with more than
  1 MB of flash (AP_MAVLINK_MSG_HIGHRES_IMU_ENABLED, GCS_config.h), SCALED_IMU always.
- Lat/lon to metres with ArduPilot's LOCATION_SCALING_FACTOR (0.011131884502145034 m per
  1e-7 degree, libraries/AP_Math/location.h); GRAVITY_MSS 9.80665.
"""

from __future__ import annotations

import enum
import math
from collections import Counter
from collections.abc import Callable, Collection
from dataclasses import dataclass
from typing import Any, cast

from pymavlink import mavutil

from smlc_rover.core.types import Measurement, StateLimits
from smlc_rover.mavlink.config import MavlinkSettings

mavlink = mavutil.mavlink

GRAVITY_MSS = 9.80665
LOCATION_SCALING_FACTOR = 0.011131884502145034  # m per 1e-7 degree of latitude
_BOOT_CLOCK_LIMIT_US = 1.0e15  # ~31 years: a larger time_usec is UNIX time, not boot time
BOOT_MS_WRAP = 2**32
"""Where time_boot_ms (uint32 ms) wraps: every 49.7 days of uptime. ArduPilot's 64-bit
clocks (HIGHRES_IMU time_usec from micros64(), FOLLOW_TARGET timestamp) do not wrap there,
while AP_HAL::millis() is millis64() cut to 32 bits; the decoder reduces the 64-bit stamps to
the same wrapping milliseconds so that every stamp of one sender is on one clock (a wrap then
looks like a sender restart of every message at once: one short recovery, not stamps of two
clocks 49.7 days apart)."""
_BOOT_US_WRAP = BOOT_MS_WRAP * 1000
_NOT_A_VEHICLE = (
    mavlink.MAV_TYPE_GCS,
    mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
    mavlink.MAV_TYPE_GIMBAL,
    mavlink.MAV_TYPE_ADSB,
)
ROVER_FIRMWARE_TYPES = (mavlink.MAV_TYPE_GROUND_ROVER, mavlink.MAV_TYPE_SURFACE_BOAT)
"""The MAV_TYPEs of ArduPilot's Rover firmware (a boat is a Rover build): the only vehicles
whose mode numbers (RoverMode) and throttle override this service knows."""
_FOLLOW_POS, _FOLLOW_VEL = 1, 2  # FOLLOW_TARGET est_capabilities bits 0 and 1
DEFAULT_LIMITS = StateLimits()
"""The built-in `[limits]`, for a decoder or link made without a service config (tests, tools)."""


class RoverMode(enum.IntEnum):
    """ArduPilot Rover custom_mode numbers (Rover/mode.h)."""

    MANUAL = 0
    ACRO = 1
    STEERING = 3
    HOLD = 4
    LOITER = 5
    FOLLOW = 6
    SIMPLE = 7
    DOCK = 8
    CIRCLE = 9
    AUTO = 10
    RTL = 11
    SMART_RTL = 12
    GUIDED = 15
    INITIALISING = 16


def _enum_name(enum: str, value: int) -> str:
    """The name of `value` in MAVLink enum `enum` (e.g. MAV_TYPE_QUADROTOR), or ENUM(value)."""
    entry = mavlink.enums.get(enum, {}).get(value)
    return entry.name if entry is not None else f"{enum}({value})"


@dataclass(frozen=True, slots=True)
class VehicleStatus:
    """A HEARTBEAT from an autopilot: armed flag, custom mode (None if not flagged), MAV_STATE.

    HEARTBEAT has no timestamp; stamp it with the receiving clock if needed.
    """

    system_id: int
    component_id: int
    armed: bool
    mode: int | None
    system_status: int
    mav_type: int
    autopilot: int

    @property
    def mode_name(self) -> str:
        """ArduPilot Rover name of the mode, or UNKNOWN(n)."""
        if self.mode is not None:
            try:
                return RoverMode(self.mode).name
            except ValueError:
                pass
        return f"UNKNOWN({self.mode})"

    @property
    def is_manual(self) -> bool:
        """True in MANUAL, the only mode where RC-override throttle drives the motors directly."""
        return self.mode == RoverMode.MANUAL

    @property
    def is_ardupilot_rover(self) -> bool:
        """Whether the heartbeat is ArduPilot Rover's (a ground rover or a boat): elsewhere
        mode 0 is not MANUAL (a copter's is STABILIZE) and the throttle is not a rover's."""
        return self.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA and self.mav_type in ROVER_FIRMWARE_TYPES

    @property
    def kind(self) -> str:
        """The heartbeat's vehicle type and autopilot, by their MAVLink names."""
        return f"{_enum_name('MAV_TYPE', self.mav_type)} on {_enum_name('MAV_AUTOPILOT', self.autopilot)}"


@dataclass(frozen=True, slots=True)
class TimedMeasurement:
    """A Measurement along the track, at `time` [s] on the sender's boot clock, from `message`."""

    time: float
    measurement: Measurement
    message: str


@dataclass(frozen=True, slots=True)
class EgoSample(TimedMeasurement):
    """A measurement of the controlled vehicle (vehicle clock)."""


@dataclass(frozen=True, slots=True)
class LeadSample(TimedMeasurement):
    """A measurement of the lead, in the vehicle's track frame (lead system's clock)."""


@dataclass(frozen=True, slots=True)
class GroundSpeed:
    """VFR_HUD groundspeed [m/s]: unsigned; VFR_HUD has no timestamp, so `time` is the
    latest vehicle boot time seen before it."""

    time: float
    speed: float


@dataclass(frozen=True, slots=True)
class RangeSample:
    """Forward DISTANCE_SENSOR reading [m] at `time` (vehicle clock); distance None = no lead
    in range (reading out of min..max, or flagged invalid)."""

    time: float
    distance: float | None
    sensor_id: int
    min_distance: float
    max_distance: float

    @property
    def lead_present(self) -> bool:
        """True when the sensor sees something within its range."""
        return self.distance is not None


@dataclass(frozen=True, slots=True)
class EstimatorReport:
    """EKF_STATUS_REPORT: the autopilot's EKF solution flags (EKF_STATUS_FLAGS). It has no
    timestamp: stamp it with the receiving clock."""

    system_id: int
    flags: int


@dataclass(frozen=True, slots=True)
class Invalid:
    """A message whose values cannot be used (NaN, inf, out of range, no heading yet), and why."""

    message: str
    system_id: int
    reason: str


Sample = VehicleStatus | EgoSample | LeadSample | GroundSpeed | RangeSample | EstimatorReport | Invalid
SAMPLE_KINDS: frozenset[type] = frozenset(
    {VehicleStatus, EgoSample, LeadSample, GroundSpeed, RangeSample, EstimatorReport}
)
"""Every kind of sample a Decoder makes (Invalid aside): one that reads them all decodes every
message it knows."""
Handler = Callable[[Any], Sample | None]


def _latlon_problem(lat: int, lon: int) -> str | None:
    """Why a lat/lon pair in 1e-7 degrees is impossible, or None."""
    if abs(lat) > 900_000_000 or abs(lon) > 1_800_000_000:
        return f"lat/lon {lat}, {lon} (1e-7 deg) out of range"
    return None


def _nonfinite_or_beyond(values: dict[str, float], limit: float) -> str | None:
    """The first field that is NaN/inf or has |value| > limit, described, or None."""
    for name, value in values.items():
        if not math.isfinite(value):
            return f"{name}={value} is not finite"
        if abs(value) > limit:
            return f"|{name}|={abs(value):.6g} exceeds the limit {limit:.6g}"
    return None


def _message_id(name: str) -> int:
    """The MAVLink id of message type `name`."""
    return cast(int, getattr(mavlink, f"MAVLINK_MSG_ID_{name}"))


def _serving(
    handlers: dict[str, tuple[Handler, tuple[type, ...]]], reads: frozenset[type]
) -> dict[str, Handler]:
    """The handlers of the messages that serve a kind of sample in `reads`."""
    return {name: handler for name, (handler, serves) in handlers.items() if not reads.isdisjoint(serves)}


class Decoder:
    """Turns messages of the vehicle and lead systems into samples.

    State kept between messages: the latest vehicle yaw (for the heading projection), the
    latest vehicle boot time, and the geodetic origin. `ignored` counts messages that
    were well formed but not for us (by reason). `reads`: the kinds of sample its user
    reads; a message that serves none of them has no handler (`handled`), and a link does
    not decode it.
    """

    def __init__(
        self,
        settings: MavlinkSettings,
        limits: StateLimits = DEFAULT_LIMITS,
        reads: Collection[type] = SAMPLE_KINDS,
    ) -> None:
        self._s = settings
        self._limits = limits
        self._fixed_heading = (
            None if settings.track_heading_deg is None else math.radians(settings.track_heading_deg)
        )
        self._yaw: tuple[float, float] | None = None  # (vehicle time, yaw)
        self._vehicle_time: float | None = None
        self._origin: tuple[int, int] | None = None  # (lat, lon) in 1e-7 degrees
        if settings.origin_lat_deg is not None and settings.origin_lon_deg is not None:
            self._origin = (round(settings.origin_lat_deg * 1e7), round(settings.origin_lon_deg * 1e7))
        self._configured_origin = self._origin is not None
        self.ignored: Counter[str] = Counter()
        kinds = frozenset(reads)
        # Each message's handler and the kinds of sample it serves: those it makes, and the
        # heading (ATTITUDE) and origin (GPS_GLOBAL_ORIGIN) that others are placed with.
        self._ego = _serving(
            {
                "HEARTBEAT": (self._heartbeat, (VehicleStatus,)),
                "ATTITUDE": (self._attitude, (EgoSample, LeadSample)),
                "LOCAL_POSITION_NED": (self._ego_local_position, (EgoSample,)),
                "HIGHRES_IMU": (self._highres_imu, (EgoSample,)),
                "SCALED_IMU": (self._scaled_imu, (EgoSample,)),
                "VFR_HUD": (self._vfr_hud, (GroundSpeed,)),
                "DISTANCE_SENSOR": (self._distance_sensor, (RangeSample,)),
                "GPS_GLOBAL_ORIGIN": (self._global_origin, (LeadSample,)),
                "EKF_STATUS_REPORT": (self._ekf_status, (EstimatorReport,)),
            },
            kinds,
        )
        self._lead = _serving(
            {
                "HEARTBEAT": (self._heartbeat, (VehicleStatus,)),
                "LOCAL_POSITION_NED": (self._lead_local_position, (LeadSample,)),
                "GLOBAL_POSITION_INT": (self._lead_global_position, (LeadSample,)),
                "FOLLOW_TARGET": (self._follow_target, (LeadSample,)),
            },
            kinds,
        )

    @property
    def handled(self) -> frozenset[tuple[int, int]]:
        """(system id, message id) of every message a handler decodes: the vehicle's and the
        lead's that serve a kind of sample read."""
        systems = ((self._s.vehicle_system, self._ego), (self._s.lead_system, self._lead))
        return frozenset(
            (system, _message_id(name))
            for system, handlers in systems
            if system is not None
            for name in handlers
        )

    def forget_vehicle(self) -> None:
        """Drop what the last autopilot told (its yaw, boot time, and origin unless configured):
        a released peer's successor is another autopilot, or the same one rebooted."""
        self._yaw = self._vehicle_time = None
        if not self._configured_origin:
            self._origin = None

    @property
    def origin(self) -> tuple[float, float] | None:
        """The geodetic origin (lat, lon) in degrees used for global lead positions, if known."""
        return None if self._origin is None else (self._origin[0] * 1e-7, self._origin[1] * 1e-7)

    def decode(self, msg: Any) -> Sample | None:
        """A sample from one message of the vehicle or lead system, or None if nothing to report."""
        system_id = msg.get_srcSystem()
        if system_id == self._s.vehicle_system:
            handlers = self._ego
        elif system_id == self._s.lead_system:
            handlers = self._lead
        else:
            self.ignored["foreign system"] += 1
            return None
        handler = handlers.get(msg.get_type())
        if handler is None:
            self.ignored["not used"] += 1
            return None
        return handler(msg)

    def _invalid(self, msg: Any, reason: str) -> Invalid:
        """An Invalid report for `msg` saying `reason`."""
        return Invalid(msg.get_type(), msg.get_srcSystem(), reason)

    def _heartbeat(self, msg: Any) -> VehicleStatus | None:
        """Status from an autopilot's HEARTBEAT; other components' heartbeats are ignored."""
        if msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID or msg.type in _NOT_A_VEHICLE:
            # an onboard computer, camera or GCS sharing the system id: not the autopilot
            self.ignored["heartbeat of a non-autopilot component"] += 1
            return None
        custom = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
        return VehicleStatus(
            system_id=msg.get_srcSystem(),
            component_id=msg.get_srcComponent(),
            armed=bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED),
            mode=msg.custom_mode if custom else None,
            system_status=msg.system_status,
            mav_type=msg.type,
            autopilot=msg.autopilot,
        )

    def _boot_time_ms(self, msg: Any, value: int) -> float:
        """Seconds from a ms boot stamp; vehicle stamps advance the vehicle clock."""
        time = value * 1e-3
        if msg.get_srcSystem() == self._s.vehicle_system:
            self._vehicle_time = time
        return time

    def _attitude(self, msg: Any) -> Invalid | None:
        """Remember the vehicle's yaw (the heading samples are projected on)."""
        problem = _nonfinite_or_beyond({"yaw": msg.yaw}, 2 * math.pi)
        if problem:
            return self._invalid(msg, problem)
        time = msg.time_boot_ms * 1e-3
        turn = self._turn_too_fast(time, msg.yaw)
        if turn:
            return self._invalid(msg, turn)
        self._yaw = (self._boot_time_ms(msg, msg.time_boot_ms), msg.yaw)
        return None

    def _turn_too_fast(self, time: float, yaw: float) -> str | None:
        """Why a new yaw is implausible after the last one: a turn faster than max_yaw_rate_deg
        (a spoofed heading re-projects every position and speed at once)."""
        if self._yaw is None or self._fixed_heading is not None:
            return None
        last_time, last_yaw = self._yaw
        dt = time - last_time
        turn = abs((yaw - last_yaw + math.pi) % (2 * math.pi) - math.pi)
        if dt < 0 or turn < 1e-6:
            return None  # a sender restart is judged on the time stamps elsewhere
        rate = math.degrees(turn) / dt if dt > 0 else math.inf
        if rate <= self._limits.max_yaw_rate_deg:
            return None
        return f"yaw turns at {rate:.3g} deg/s, beyond max_yaw_rate_deg {self._limits.max_yaw_rate_deg:g}"

    def _heading(self, age_reference: float | None) -> float | str:
        """The track heading [rad], or why there is none (no ATTITUDE yet, or too old)."""
        if self._fixed_heading is not None:
            return self._fixed_heading
        if self._yaw is None:
            return "no heading yet (no ATTITUDE received)"
        yaw_time, yaw = self._yaw
        if age_reference is not None and abs(age_reference - yaw_time) > self._s.heading_max_age:
            return (
                f"heading is {abs(age_reference - yaw_time):.3f} s old "
                f"(heading_max_age {self._s.heading_max_age} s)"
            )
        return yaw

    def _along(
        self, msg: Any, north: float, east: float, v_north: float, v_east: float, age_reference: float | None
    ) -> Measurement | Invalid:
        """Position and speed projected on the heading, validated against the limits."""
        heading = self._heading(age_reference)
        if isinstance(heading, str):
            return self._invalid(msg, heading)
        position = {"north": north, "east": east}
        velocity = {"v_north": v_north, "v_east": v_east}
        problem = _nonfinite_or_beyond(position, self._limits.max_position) or _nonfinite_or_beyond(
            velocity, self._limits.max_speed
        )
        if problem:
            return self._invalid(msg, problem)
        c, s = math.cos(heading), math.sin(heading)
        return Measurement(position=north * c + east * s, speed=v_north * c + v_east * s)

    def _ego_local_position(self, msg: Any) -> EgoSample | Invalid:
        """The vehicle's along-track position and speed, on its own clock."""
        time = self._boot_time_ms(msg, msg.time_boot_ms)
        measurement = self._along(msg, msg.x, msg.y, msg.vx, msg.vy, time)
        if isinstance(measurement, Invalid):
            return measurement
        return EgoSample(time, measurement, "LOCAL_POSITION_NED")

    def _lead_local_position(self, msg: Any) -> LeadSample | Invalid:
        """The lead's along-track position and speed from its local frame."""
        # The lead's local frame is assumed to share the vehicle's origin (true in sitl).
        measurement = self._along(msg, msg.x, msg.y, msg.vx, msg.vy, self._vehicle_time)
        if isinstance(measurement, Invalid):
            return measurement
        return LeadSample(msg.time_boot_ms * 1e-3, measurement, "LOCAL_POSITION_NED")

    def _north_east(self, msg: Any, lat: int, lon: int) -> tuple[float, float] | Invalid:
        """Metres north and east of the origin (equirectangular, as ArduPilot's Location)."""
        if self._origin is None:
            return self._invalid(
                msg,
                "no origin yet (set origin_lat_deg/origin_lon_deg or stream the vehicle's GPS_GLOBAL_ORIGIN)",
            )
        problem = _latlon_problem(lat, lon)
        if problem:
            return self._invalid(msg, problem)
        if lat == 0 and lon == 0:
            return self._invalid(msg, "no position fix (lat = lon = 0)")
        lat0, lon0 = self._origin
        d_lon = (lon - lon0 + 1_800_000_000) % 3_600_000_000 - 1_800_000_000
        scale = math.cos(math.radians((lat + lat0) * 0.5e-7))
        return (lat - lat0) * LOCATION_SCALING_FACTOR, d_lon * LOCATION_SCALING_FACTOR * scale

    def _lead_global_position(self, msg: Any) -> LeadSample | Invalid:
        """The lead's along-track position (from lat/lon) and speed (cm/s)."""
        north_east = self._north_east(msg, msg.lat, msg.lon)
        if isinstance(north_east, Invalid):
            return north_east
        v_north, v_east = msg.vx * 0.01, msg.vy * 0.01  # cm/s
        measurement = self._along(msg, *north_east, v_north, v_east, self._vehicle_time)
        if isinstance(measurement, Invalid):
            return measurement
        return LeadSample(msg.time_boot_ms * 1e-3, measurement, "GLOBAL_POSITION_INT")

    def _follow_target(self, msg: Any) -> LeadSample | Invalid:
        """The lead from FOLLOW_TARGET; quantities its capabilities lack are NaN."""
        caps = msg.est_capabilities
        if not caps & (_FOLLOW_POS | _FOLLOW_VEL):
            return self._invalid(msg, "est_capabilities has neither position nor velocity")
        north, east = 0.0, 0.0
        if caps & _FOLLOW_POS:
            north_east = self._north_east(msg, msg.lat, msg.lon)
            if isinstance(north_east, Invalid):
                return north_east
            north, east = north_east
        v_north, v_east = (msg.vel[0], msg.vel[1]) if caps & _FOLLOW_VEL else (0.0, 0.0)
        measurement = self._along(msg, north, east, v_north, v_east, self._vehicle_time)
        if isinstance(measurement, Invalid):
            return measurement
        measurement = Measurement(
            position=measurement.position if caps & _FOLLOW_POS else math.nan,
            speed=measurement.speed if caps & _FOLLOW_VEL else math.nan,
        )
        return LeadSample((msg.timestamp % BOOT_MS_WRAP) * 1e-3, measurement, "FOLLOW_TARGET")

    def _accel(self, msg: Any, time: float, xacc: float) -> EgoSample | Invalid:
        """Forward (body x) acceleration [m/s^2] as an ego sample, validated."""
        problem = _nonfinite_or_beyond({"xacc": xacc}, self._limits.max_accel)
        if problem:
            return self._invalid(msg, problem)
        return EgoSample(time, Measurement(accel=xacc), msg.get_type())

    def _highres_imu(self, msg: Any) -> EgoSample | Invalid | None:
        """Acceleration of the primary IMU (id 0) in m/s^2, stamped in us since boot (reduced to
        the wrapping ms clock's range, BOOT_MS_WRAP)."""
        if msg.id != 0:
            self.ignored["HIGHRES_IMU of a secondary IMU"] += 1
            return None
        if msg.time_usec > _BOOT_CLOCK_LIMIT_US:
            return self._invalid(msg, "time_usec is UNIX time, not time since boot")
        time = (msg.time_usec % _BOOT_US_WRAP) * 1e-6  # on time_boot_ms's clock (BOOT_MS_WRAP)
        self._vehicle_time = time
        return self._accel(msg, time, msg.xacc)

    def _scaled_imu(self, msg: Any) -> EgoSample | Invalid:
        """Acceleration from mG."""
        time = self._boot_time_ms(msg, msg.time_boot_ms)
        return self._accel(msg, time, msg.xacc * 1e-3 * GRAVITY_MSS)

    def _vfr_hud(self, msg: Any) -> GroundSpeed | Invalid:
        """Unsigned groundspeed, stamped with the latest vehicle time."""
        if self._vehicle_time is None:
            return self._invalid(msg, "no vehicle time yet (VFR_HUD has no timestamp)")
        problem = _nonfinite_or_beyond({"groundspeed": msg.groundspeed}, self._limits.max_speed)
        if problem:
            return self._invalid(msg, problem)
        return GroundSpeed(self._vehicle_time, msg.groundspeed)

    def _distance_sensor(self, msg: Any) -> RangeSample | Invalid | None:
        """Forward range in m; out of min..max or flagged invalid means no lead."""
        if msg.orientation != mavlink.MAV_SENSOR_ROTATION_NONE:
            self.ignored["DISTANCE_SENSOR not facing forward"] += 1
            return None
        if self._s.range_sensor_id is not None and msg.id != self._s.range_sensor_id:
            self.ignored["DISTANCE_SENSOR of another sensor id"] += 1
            return None
        time = self._boot_time_ms(msg, msg.time_boot_ms)
        if msg.min_distance > msg.max_distance:
            return self._invalid(
                msg, f"min_distance {msg.min_distance} cm > max_distance {msg.max_distance} cm"
            )
        in_range = msg.min_distance <= msg.current_distance <= msg.max_distance
        valid_signal = msg.signal_quality != 1  # 1 = invalid signal (0 = unknown)
        distance = msg.current_distance * 0.01 if in_range and valid_signal else None
        return RangeSample(time, distance, msg.id, msg.min_distance * 0.01, msg.max_distance * 0.01)

    def _ekf_status(self, msg: Any) -> EstimatorReport:
        """The EKF's health flags (what the service gates ACTIVE on, see service.states)."""
        return EstimatorReport(msg.get_srcSystem(), msg.flags)

    def _global_origin(self, msg: Any) -> Invalid | None:
        """Adopt the vehicle's EKF origin unless one is configured."""
        if self._configured_origin:
            self.ignored["GPS_GLOBAL_ORIGIN (origin configured)"] += 1
        elif problem := _latlon_problem(msg.latitude, msg.longitude):
            return self._invalid(msg, problem)
        else:
            self._origin = (msg.latitude, msg.longitude)
        return None
