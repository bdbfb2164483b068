"""Each value of the SITL's streamed messages lands in the field it is meant for.

The builders pass their values by position (sitl.mavlink_out, wire.Fields), and
test_sitl_builders only proves their frames equal pymavlink's for the same positions: a
swapped pair would pass there. Here every frame is decoded by pymavlink and read by field
name against the world sample it was built from, on a track heading 30 deg east of north.
"""

from __future__ import annotations

import io
import math

import pytest

from sitl.config import HomeConfig, SensorConfig
from sitl.mavlink_out import GRAVITY, LEAD_STREAMS, VEHICLE_STREAMS, View, mavlink
from sitl.world import Sample
from smlc_rover.mavlink import wire

HOME = HomeConfig(lat=47.0, lon=8.0, alt=400.0, heading=30.0)
SENSOR = SensorConfig(range_min=0.2, range_max=20.0)
SAMPLE = Sample(
    t=12.34,
    ego=(50.0, 4.0, 0.3),
    lead=(62.0, 4.5, -0.2),
    ego_measured=(50.1, 4.1, 0.35),
    lead_measured=(62.2, 4.4),
    range_measured=12.05,
    lead_visible=True,
    throttle=-0.42,
    braking=True,
)
VIEW = View(SAMPLE, True, 0, 7, 1_700_000_000_000_000, HOME, SENSOR, ekf_flags=0x33F)
HEADING = math.radians(HOME.heading)
BOOT_MS = round(SAMPLE.t * 1000)


def decoded(build) -> object:
    """The builder's frame for VIEW as pymavlink decodes it."""
    mav = mavlink.MAVLink(io.BytesIO(), 1, 1)
    (msg,) = mavlink.MAVLink(None, 1, 1).parse_buffer(wire.frame(mav, build(VIEW)))
    return msg


def along(north: float, east: float) -> float:
    """The component of a north/east vector along the track."""
    return north * math.cos(HEADING) + east * math.sin(HEADING)


def across(north: float, east: float) -> float:
    """The component of a north/east vector across the track (zero on a straight track)."""
    return -north * math.sin(HEADING) + east * math.cos(HEADING)


def metres_from_home(lat: int, lon: int) -> tuple[float, float]:
    """North and east [m] of a degE7 latitude and longitude from HOME (flat earth)."""
    north = math.radians(lat * 1e-7 - HOME.lat) * 6378137.0
    east = math.radians(lon * 1e-7 - HOME.lon) * 6378137.0 * math.cos(math.radians(HOME.lat))
    return north, east


def test_vehicle_heartbeat_sys_status_and_time() -> None:
    beat = decoded(VEHICLE_STREAMS["HEARTBEAT"])
    assert (beat.type, beat.autopilot, beat.custom_mode) == (
        mavlink.MAV_TYPE_GROUND_ROVER,
        mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
        0,
    )
    assert beat.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert (beat.system_status, beat.mavlink_version) == (mavlink.MAV_STATE_ACTIVE, 3)
    status = decoded(VEHICLE_STREAMS["SYS_STATUS"])
    assert (status.errors_comm, status.voltage_battery, status.battery_remaining) == (7, 12600, -1)
    assert status.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_GEOFENCE
    clock = decoded(VEHICLE_STREAMS["SYSTEM_TIME"])
    assert clock.time_boot_ms == BOOT_MS
    assert clock.time_unix_usec == VIEW.epoch_us + round(SAMPLE.t * 1e6)


def test_origin_and_home_are_home() -> None:
    for name in ("GPS_GLOBAL_ORIGIN", "HOME_POSITION"):
        msg = decoded(VEHICLE_STREAMS[name])
        assert (msg.latitude, msg.longitude, msg.altitude) == (470000000, 80000000, 400000), name


def test_attitude_and_imu() -> None:
    att = decoded(VEHICLE_STREAMS["ATTITUDE"])
    assert (att.time_boot_ms, att.roll, att.pitch) == (BOOT_MS, 0.0, 0.0)
    assert att.yaw == pytest.approx(HEADING, abs=1e-6)
    imu = decoded(VEHICLE_STREAMS["HIGHRES_IMU"])
    assert imu.time_usec == round(SAMPLE.t * 1e6)
    assert (imu.xacc, imu.yacc, imu.zacc) == pytest.approx((SAMPLE.ego_measured[2], 0.0, -GRAVITY))
    assert imu.temperature == 25.0


@pytest.mark.parametrize(
    ("streams", "measured"),
    [(VEHICLE_STREAMS, SAMPLE.ego_measured[:2]), (LEAD_STREAMS, SAMPLE.lead_measured)],
    ids=["vehicle", "lead"],
)
def test_positions_and_velocities_lie_along_the_track(streams, measured) -> None:
    position, speed = measured
    local = decoded(streams["LOCAL_POSITION_NED"])  # float32 fields: within 1e-4
    assert local.time_boot_ms == BOOT_MS
    assert (along(local.x, local.y), across(local.x, local.y), local.z) == pytest.approx(
        (position, 0, 0), abs=1e-4
    )
    assert (along(local.vx, local.vy), across(local.vx, local.vy), local.vz) == pytest.approx(
        (speed, 0, 0), abs=1e-4
    )
    glob = decoded(streams["GLOBAL_POSITION_INT"])
    north, east = metres_from_home(glob.lat, glob.lon)
    assert (along(north, east), across(north, east)) == pytest.approx((position, 0.0), abs=0.02)
    assert (glob.alt, glob.relative_alt, glob.hdg) == (400000, 0, 3000)
    assert along(glob.vx, glob.vy) == pytest.approx(speed * 100, abs=1)


def test_vfr_hud_and_distance_sensor() -> None:
    hud = decoded(VEHICLE_STREAMS["VFR_HUD"])
    assert (hud.groundspeed, hud.airspeed) == pytest.approx((SAMPLE.ego_measured[1],) * 2)
    assert (hud.heading, hud.throttle, hud.alt, hud.climb) == (30, 42, 400.0, 0.0)
    rng = decoded(VEHICLE_STREAMS["DISTANCE_SENSOR"])
    assert (rng.min_distance, rng.max_distance, rng.current_distance) == (20, 2000, 1205)
    assert (rng.type, rng.orientation, rng.signal_quality) == (
        mavlink.MAV_DISTANCE_SENSOR_LASER,
        mavlink.MAV_SENSOR_ROTATION_NONE,
        100,
    )


def test_ekf_status_and_follow_target() -> None:
    ekf = decoded(VEHICLE_STREAMS["EKF_STATUS_REPORT"])
    assert ekf.flags == 0x33F
    assert ekf.pos_horiz_variance == pytest.approx(0.02)
    target = decoded(LEAD_STREAMS["FOLLOW_TARGET"])
    north, east = metres_from_home(target.lat, target.lon)
    assert along(north, east) == pytest.approx(SAMPLE.lead_measured[0], abs=0.02)
    assert along(*target.vel[:2]) == pytest.approx(SAMPLE.lead_measured[1])
    assert along(*target.acc[:2]) == pytest.approx(SAMPLE.lead[2])
    assert target.alt == pytest.approx(400.0)
    assert target.attitude_q[0] == pytest.approx(math.cos(HEADING / 2))
    assert target.attitude_q[3] == pytest.approx(math.sin(HEADING / 2))
