"""MAVLink messages the endpoint emits, built from one period's sample of the world.

Positions lie on a straight track from home along the configured heading (flat
earth; both systems share the home origin of LOCAL_POSITION_NED). The ego's
position is its front bumper, the lead's its rear bumper. int32 fields of a NaN
measurement carry INT32_MAX (unknown), DISTANCE_SENSOR carries UINT16_MAX.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from importlib.metadata import version as package_version
from typing import NamedTuple

from pymavlink import mavutil

from sitl.config import HomeConfig, SensorConfig
from sitl.world import Sample
from smlc_rover.mavlink import wire
from smlc_rover.mavlink.untyped import Message

mavlink = mavutil.mavlink

EARTH_RADIUS = 6378137.0
GRAVITY = 9.80665
INT32_UNKNOWN = 2**31 - 1
UINT16_UNKNOWN = 2**16 - 1
INT16_UNKNOWN = 2**15 - 1
CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
)

# The streamed messages are built as wire.Fields: their constructors' values, packed into the
# frames pymavlink's objects would make, without building those objects (every period).
# Every field is given, extension fields included.
_new_heartbeat = wire.builder(mavlink.MAVLink_heartbeat_message)
_new_sys_status = wire.builder(mavlink.MAVLink_sys_status_message)
_new_system_time = wire.builder(mavlink.MAVLink_system_time_message)
_new_gps_global_origin = wire.builder(mavlink.MAVLink_gps_global_origin_message)
_new_home_position = wire.builder(mavlink.MAVLink_home_position_message)
_new_attitude = wire.builder(mavlink.MAVLink_attitude_message)
_new_highres_imu = wire.builder(mavlink.MAVLink_highres_imu_message)
_new_global_position_int = wire.builder(mavlink.MAVLink_global_position_int_message)
_new_local_position_ned = wire.builder(mavlink.MAVLink_local_position_ned_message)
_new_vfr_hud = wire.builder(mavlink.MAVLink_vfr_hud_message)
_new_distance_sensor = wire.builder(mavlink.MAVLink_distance_sensor_message)
_new_ekf_status_report = wire.builder(mavlink.MAVLink_ekf_status_report_message)
_new_follow_target = wire.builder(mavlink.MAVLink_follow_target_message)


class View(NamedTuple):
    """What the builders need besides the sample: the autopilot's state and static settings.

    Built every period: a named tuple costs a fraction of a frozen dataclass's __init__."""

    sample: Sample
    armed: bool
    mode: int
    errors_comm: int
    epoch_us: int
    home: HomeConfig
    sensor: SensorConfig
    ekf_flags: int = 0x33F
    """EKF_STATUS_REPORT flags (sitl.profile: healthy unless an autopilot profile boots)."""
    system_status: int | None = None
    """The heartbeat's MAV_STATE if the profile overrides it (None: from the arming state)."""
    clock_offset: float = 0.0
    """Added to the sample's time in time_boot_ms: the JSON backend's lead keeps one clock
    (physics time) across the held phase and the scenario's start."""


def _ms(view: View) -> int:
    return round((view.sample.t + view.clock_offset) * 1000.0)


def _track(view: View, position: float, speed: float) -> tuple[float, float, float, float]:
    """North and east position [m] and velocity [m/s] of a point on the track."""
    h = math.radians(view.home.heading)
    c, s = math.cos(h), math.sin(h)
    return position * c, position * s, speed * c, speed * s


def _int_or_unknown(value: float, limit: int = INT32_UNKNOWN) -> int:
    """round(value) clamped to the int field, or the field's unknown marker for NaN."""
    if not math.isfinite(value):
        return limit
    return max(-limit, min(limit - 1, round(value)))


def _lat_lon(view: View, north: float, east: float) -> tuple[int, int]:
    """Latitude and longitude [degE7] of a point `north` and `east` metres from home."""
    home = view.home
    lat = home.lat + math.degrees(north / EARTH_RADIUS)
    lon = home.lon + math.degrees(east / (EARTH_RADIUS * math.cos(math.radians(home.lat))))
    return _int_or_unknown(lat * 1e7), _int_or_unknown(lon * 1e7)


def _global(view: View, position: float, speed: float) -> Message:
    """GLOBAL_POSITION_INT of a point `position` metres along the track."""
    north, east, vn, ve = _track(view, position, speed)
    home = view.home
    lat, lon = _lat_lon(view, north, east)
    return _new_global_position_int(
        _ms(view),
        lat,
        lon,
        round(home.alt * 1000.0),
        0,
        _int_or_unknown(vn * 100.0, INT16_UNKNOWN),
        _int_or_unknown(ve * 100.0, INT16_UNKNOWN),
        0,
        round(home.heading * 100.0) % 36000,
    )


def _local(view: View, position: float, speed: float) -> Message:
    north, east, vn, ve = _track(view, position, speed)
    return _new_local_position_ned(_ms(view), north, east, 0.0, vn, ve, 0.0)


def heartbeat(view: View) -> Message:
    """The vehicle's HEARTBEAT: a ground rover with ArduPilot's mode numbering."""
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if view.armed:
        base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    status = mavlink.MAV_STATE_ACTIVE if view.armed else mavlink.MAV_STATE_STANDBY
    if view.system_status is not None:
        status = view.system_status
    return _new_heartbeat(
        mavlink.MAV_TYPE_GROUND_ROVER,
        mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
        base,
        view.mode,
        status,
        3,
    )


def lead_heartbeat(view: View) -> Message:
    """The lead's HEARTBEAT: a ground rover with no autopilot of its own."""
    return _new_heartbeat(
        mavlink.MAV_TYPE_GROUND_ROVER,
        mavlink.MAV_AUTOPILOT_INVALID,
        0,
        0,
        mavlink.MAV_STATE_ACTIVE,
        3,
    )


def sys_status(view: View) -> Message:
    """SYS_STATUS; errors_comm counts the ignored bad input (see sitl.counters).

    The geofence is reported healthy, as ArduPilot does without a fence (MAVProxy
    would announce a breach otherwise).
    """
    sensors = (
        mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | mavlink.MAV_SYS_STATUS_SENSOR_GPS
        | mavlink.MAV_SYS_STATUS_SENSOR_LASER_POSITION
    )
    healthy = sensors | mavlink.MAV_SYS_STATUS_GEOFENCE  # no fence, so never breached
    return _new_sys_status(
        sensors,
        sensors,
        healthy,
        0,
        12600,
        -1,
        -1,
        0,
        min(view.errors_comm, 65535),
        0,
        0,
        0,
        0,
        0,
        0,
        0,
    )


def system_time(view: View) -> Message:
    """SYSTEM_TIME: boot time is simulation time; Unix time is the start's wall clock plus it."""
    unix_us = view.epoch_us + round(view.sample.t * 1e6)
    return _new_system_time(unix_us, _ms(view))


def gps_global_origin(view: View) -> Message:
    """GPS_GLOBAL_ORIGIN: home, the origin of LOCAL_POSITION_NED for both systems."""
    home = view.home
    return _new_gps_global_origin(
        round(home.lat * 1e7),
        round(home.lon * 1e7),
        round(home.alt * 1000.0),
        round(view.sample.t * 1e6),
    )


def home_position(view: View) -> Message:
    """HOME_POSITION at the start of the track."""
    home = view.home
    return _new_home_position(
        round(home.lat * 1e7),
        round(home.lon * 1e7),
        round(home.alt * 1000.0),
        0.0,
        0.0,
        0.0,
        (1.0, 0.0, 0.0, 0.0),
        0.0,
        0.0,
        0.0,
        round(view.sample.t * 1e6),
    )


def attitude(view: View) -> Message:
    """ATTITUDE: level, yaw = the track heading."""
    yaw = math.remainder(math.radians(view.home.heading), 2.0 * math.pi)
    return _new_attitude(_ms(view), 0.0, 0.0, yaw, 0.0, 0.0, 0.0)


def highres_imu(view: View) -> Message:
    """HIGHRES_IMU: body-frame acceleration (x forward along the track, z down reads -g)."""
    accel = view.sample.ego_measured[2]
    return _new_highres_imu(
        round(view.sample.t * 1e6),
        accel,
        0.0,
        -GRAVITY,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        25.0,
        0b111,
        0,
    )


def global_position_int(view: View) -> Message:
    """The vehicle's GLOBAL_POSITION_INT (measured)."""
    x, v, _ = view.sample.ego_measured
    return _global(view, x, v)


def vfr_hud(view: View) -> Message:
    """VFR_HUD: groundspeed, heading, |throttle| in percent."""
    v = view.sample.ego_measured[1]
    return _new_vfr_hud(
        v,
        v,
        round(view.home.heading) % 360,
        round(abs(view.sample.throttle) * 100.0),
        view.home.alt,
        0.0,
    )


def distance_sensor(view: View) -> Message:
    """DISTANCE_SENSOR: forward range to the lead [cm]; above the range it reads max + 1."""
    sensor = view.sensor
    lo, hi = round(sensor.range_min * 100.0), round(sensor.range_max * 100.0)
    gap = view.sample.range_measured
    if not math.isfinite(gap):
        distance, quality = UINT16_UNKNOWN, 1
    else:
        distance, quality = max(lo, min(hi + 1, round(gap * 100.0))), 100
    return _new_distance_sensor(
        _ms(view),
        lo,
        hi,
        distance,
        mavlink.MAV_DISTANCE_SENSOR_LASER,
        0,
        mavlink.MAV_SENSOR_ROTATION_NONE,
        255,
        0.0,
        0.0,
        (0.0, 0.0, 0.0, 0.0),
        quality,
    )


def ekf_status_report(view: View) -> Message:
    """EKF_STATUS_REPORT: the profile's flags; variances small when healthy, as ArduPilot's."""
    variance = 0.02 if view.ekf_flags & mavlink.EKF_POS_HORIZ_ABS else 1.0
    return _new_ekf_status_report(view.ekf_flags, variance, variance, variance, variance, 0.0, 0.0)


def local_position_ned(view: View) -> Message:
    """The vehicle's LOCAL_POSITION_NED (measured); the last message of each lockstep batch."""
    x, v, _ = view.sample.ego_measured
    return _local(view, x, v)


def lead_global_position_int(view: View) -> Message:
    """The lead's GLOBAL_POSITION_INT (measured)."""
    return _global(view, *view.sample.lead_measured)


def lead_local_position_ned(view: View) -> Message:
    """The lead's LOCAL_POSITION_NED (measured), in the vehicle's local frame."""
    return _local(view, *view.sample.lead_measured)


def follow_target(view: View) -> Message:
    """The lead as FOLLOW_TARGET: position, velocity and acceleration (true acceleration)."""
    position, speed = view.sample.lead_measured
    north, east, vn, ve = _track(view, position, speed)
    lat, lon = _lat_lon(view, north, east)
    _, _, an, ae = _track(view, 0.0, view.sample.lead[2])
    half = math.radians(view.home.heading) / 2.0
    return _new_follow_target(
        _ms(view),
        0b111,
        lat,
        lon,
        view.home.alt,
        (vn, ve, 0.0),
        (an, ae, 0.0),
        (math.cos(half), 0.0, 0.0, math.sin(half)),
        (0.0, 0.0, 0.0),
        (0.0, 0.0, 0.0),
        0,
    )


def autopilot_version(view: View) -> Message:
    """AUTOPILOT_VERSION: this package's version as the flight software version."""
    digits = [int(d) for d in re.findall(r"\d+", package_version("smlc-rover"))] + [0, 0, 0]
    major, minor, patch = digits[:3]
    version = (major << 24) | (minor << 16) | (patch << 8) | mavlink.FIRMWARE_VERSION_TYPE_DEV
    return mavlink.MAVLink_autopilot_version_message(
        CAPABILITIES,
        version,
        0,
        0,
        0,
        [0] * 8,
        [0] * 8,
        [0] * 8,
        0,
        0,
        0,
    )


Builder = Callable[[View], Message]

VEHICLE_STREAMS: dict[str, Builder] = {
    "HEARTBEAT": heartbeat,
    "SYS_STATUS": sys_status,
    "SYSTEM_TIME": system_time,
    "GPS_GLOBAL_ORIGIN": gps_global_origin,
    "HOME_POSITION": home_position,
    "ATTITUDE": attitude,
    "HIGHRES_IMU": highres_imu,
    "GLOBAL_POSITION_INT": global_position_int,
    "VFR_HUD": vfr_hud,
    "DISTANCE_SENSOR": distance_sensor,
    "EKF_STATUS_REPORT": ekf_status_report,
    "LOCAL_POSITION_NED": local_position_ned,
}
LEAD_STREAMS: dict[str, Builder] = {
    "HEARTBEAT": lead_heartbeat,
    "GLOBAL_POSITION_INT": lead_global_position_int,
    "FOLLOW_TARGET": follow_target,
    "LOCAL_POSITION_NED": lead_local_position_ned,
}
VEHICLE_ON_REQUEST: dict[str, Builder] = {"AUTOPILOT_VERSION": autopilot_version}
LEAD_SENSED = {"GLOBAL_POSITION_INT", "FOLLOW_TARGET", "LOCAL_POSITION_NED"}
"""Lead messages withheld during a lead-sensor dropout (with the vehicle's DISTANCE_SENSOR)."""


def message_name(msg_id: int) -> str | None:
    """The name of a message id in the dialect, or None."""
    cls = mavlink.mavlink_map.get(msg_id)
    return None if cls is None else cls.msgname
