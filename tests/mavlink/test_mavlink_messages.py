"""Decoding of every supported message into typed samples: projection, units, clocks, validation."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import pytest
from mavlink_helpers import LEAD, VEHICLE, mavlink

from smlc_rover.mavlink import (
    EgoSample,
    GroundSpeed,
    Invalid,
    LeadSample,
    MavlinkSettings,
    RangeSample,
    VehicleStatus,
)
from smlc_rover.mavlink.messages import BOOT_MS_WRAP, GRAVITY_MSS, LOCATION_SCALING_FACTOR, Decoder

M = mavlink.MAVLink(None)  # only used to build message objects
SETTINGS = MavlinkSettings(vehicle_system=VEHICLE, lead_system=LEAD)
YAW = math.radians(30.0)
LAT0, LON0 = 473_977_420, 85_455_940  # 1e-7 degrees


@pytest.fixture
def feed(decode: Callable[..., Any]) -> Callable[..., Any]:
    """feed(decoder, msg, system=VEHICLE) -> what the decoder makes of the wire-decoded msg."""
    return lambda decoder, msg, system=VEHICLE: decoder.decode(decode(msg, system))


def attitude(t_ms: int, yaw: float = YAW) -> Any:
    return M.attitude_encode(t_ms, 0.0, 0.0, yaw, 0.0, 0.0, 0.0)


def local_position(t_ms: int, x: float, y: float, vx: float, vy: float) -> Any:
    return M.local_position_ned_encode(t_ms, x, y, 0.0, vx, vy, 0.0)


def heartbeat(
    base_mode: int,
    custom_mode: int,
    mav_type: int = mavlink.MAV_TYPE_GROUND_ROVER,
    autopilot: int = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
) -> Any:
    return M.heartbeat_encode(mav_type, autopilot, base_mode, custom_mode, mavlink.MAV_STATE_ACTIVE)


def distance(
    t_ms: int,
    cm: int,
    low: int = 20,
    high: int = 4000,
    orientation: int = 0,
    sensor_id: int = 0,
    quality: int = 0,
) -> Any:
    return M.distance_sensor_encode(
        t_ms, low, high, cm, 0, sensor_id, orientation, 255, signal_quality=quality
    )


def test_heartbeat_armed_manual(feed: Callable[..., Any]) -> None:
    flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    status = feed(Decoder(SETTINGS), heartbeat(flags, 0))
    assert isinstance(status, VehicleStatus)
    assert status.armed and status.mode == 0 and status.is_manual and status.mode_name == "MANUAL"
    assert (status.system_id, status.component_id) == (VEHICLE, 1)
    assert status.system_status == mavlink.MAV_STATE_ACTIVE


def test_heartbeat_modes_and_disarmed(feed: Callable[..., Any]) -> None:
    decoder = Decoder(SETTINGS)
    custom = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    for number, name in ((4, "HOLD"), (15, "GUIDED"), (42, "UNKNOWN(42)")):
        status = feed(decoder, heartbeat(custom, number))
        assert not status.armed and status.mode == number and status.mode_name == name
        assert not status.is_manual
    assert feed(decoder, heartbeat(0, 0)).mode is None  # custom mode not flagged


def test_heartbeat_of_an_onboard_computer_on_the_vehicle_id_is_ignored(feed: Callable[..., Any]) -> None:
    decoder = Decoder(SETTINGS)
    armed_looking = heartbeat(
        mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
        0,
        mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
        mavlink.MAV_AUTOPILOT_INVALID,
    )
    assert feed(decoder, armed_looking) is None
    assert decoder.ignored["heartbeat of a non-autopilot component"] == 1


def test_local_position_projected_on_attitude_yaw(feed: Callable[..., Any]) -> None:
    decoder = Decoder(SETTINGS)
    assert feed(decoder, attitude(1000)) is None
    sample = feed(decoder, local_position(1010, 8.0, 3.0, 2.0, -1.0))
    assert isinstance(sample, EgoSample) and sample.message == "LOCAL_POSITION_NED"
    assert sample.time == pytest.approx(1.010)
    c, s = math.cos(YAW), math.sin(YAW)
    assert sample.measurement.position == pytest.approx(8.0 * c + 3.0 * s, rel=1e-6)
    assert sample.measurement.speed == pytest.approx(2.0 * c - 1.0 * s, rel=1e-6)
    assert math.isnan(sample.measurement.accel)


def test_driving_backwards_gives_negative_speed(feed: Callable[..., Any]) -> None:
    decoder = Decoder(SETTINGS)
    feed(decoder, attitude(0, yaw=0.0))
    sample = feed(decoder, local_position(5, -1.0, 0.0, -0.7, 0.0))
    assert sample.measurement.speed == pytest.approx(-0.7, rel=1e-6)


def test_position_without_or_with_stale_heading_is_invalid(feed: Callable[..., Any]) -> None:
    decoder = Decoder(SETTINGS)
    no_heading = feed(decoder, local_position(100, 1.0, 0.0, 1.0, 0.0))
    assert isinstance(no_heading, Invalid) and "no heading" in no_heading.reason
    feed(decoder, attitude(100))
    stale = feed(decoder, local_position(700, 1.0, 0.0, 1.0, 0.0))  # 0.6 s > 0.5 s
    assert isinstance(stale, Invalid) and "heading_max_age" in stale.reason


def test_fixed_track_heading_needs_no_attitude(feed: Callable[..., Any]) -> None:
    decoder = Decoder(replace(SETTINGS, track_heading_deg=90.0))
    sample = feed(decoder, local_position(0, 2.0, 5.0, 0.5, 1.5))
    assert sample.measurement.position == pytest.approx(5.0, abs=1e-6)
    assert sample.measurement.speed == pytest.approx(1.5, abs=1e-6)


@pytest.mark.parametrize(
    ("values", "reason"),
    [
        ((1.0, 0.0, math.nan, 0.0), "v_north=nan is not finite"),
        ((math.inf, 0.0, 1.0, 0.0), "north=inf is not finite"),
        ((1.0, 0.0, 0.0, 80.0), "|v_east|=80 exceeds"),
        ((2.0e5, 0.0, 0.0, 0.0), "|north|=200000 exceeds"),
    ],
)
def test_nonfinite_or_out_of_range_position_is_invalid(
    feed: Callable[..., Any], values: tuple[float, ...], reason: str
) -> None:
    decoder = Decoder(SETTINGS)
    feed(decoder, attitude(0))
    result = feed(decoder, local_position(1, *values))
    assert isinstance(result, Invalid)
    assert result.message == "LOCAL_POSITION_NED" and result.system_id == VEHICLE
    assert reason in result.reason


def test_nan_yaw_is_invalid_and_not_used(feed: Callable[..., Any]) -> None:
    decoder = Decoder(SETTINGS)
    bad = feed(decoder, attitude(0, yaw=math.nan))
    assert isinstance(bad, Invalid) and "yaw=nan" in bad.reason
    assert isinstance(feed(decoder, local_position(1, 1.0, 0.0, 0.0, 0.0)), Invalid)


def test_scaled_imu_milli_g_to_m_s2(feed: Callable[..., Any]) -> None:
    sample = feed(Decoder(SETTINGS), M.scaled_imu_encode(2500, 1000, -50, -1000, 0, 0, 0, 0, 0, 0))
    assert isinstance(sample, EgoSample) and sample.message == "SCALED_IMU"
    assert sample.time == pytest.approx(2.5)
    assert sample.measurement.accel == pytest.approx(GRAVITY_MSS)
    assert math.isnan(sample.measurement.position) and math.isnan(sample.measurement.speed)


def test_highres_imu_m_s2_and_microseconds(feed: Callable[..., Any]) -> None:
    decoder = Decoder(SETTINGS)
    imu = M.highres_imu_encode(3_250_000, 0.75, 0.1, -9.8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 20, 0, id=0)
    sample = feed(decoder, imu)
    assert sample.time == pytest.approx(3.25) and sample.measurement.accel == pytest.approx(0.75)
    second_imu = M.highres_imu_encode(3_250_000, 5.0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 20, 0, id=1)
    assert feed(decoder, second_imu) is None
    unix = M.highres_imu_encode(1_700_000_000_000_000, 0.1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 20, 0)
    assert "UNIX" in feed(decoder, unix).reason
    nan = M.highres_imu_encode(3_260_000, math.nan, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 20, 0)
    assert "xacc=nan" in feed(decoder, nan).reason


def test_64_bit_stamps_are_on_the_wrapping_clock_of_time_boot_ms(feed: Callable[..., Any]) -> None:
    """time_boot_ms (uint32) wraps after 49.7 days, HIGHRES_IMU's time_usec and FOLLOW_TARGET's
    timestamp (uint64) do not: reduced, every stamp of a sender stays on one clock (red team:
    an IMU 49.7 days ahead made every later position "already covered")."""
    decoder = Decoder(replace(SETTINGS, track_heading_deg=0.0))
    uptime_ms = BOOT_MS_WRAP + 1500  # 1.5 s past the wrap
    imu = M.highres_imu_encode(uptime_ms * 1000 + 250, 0.5, 0, -9.8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 20, 0, id=0)
    position = feed(decoder, local_position(uptime_ms % BOOT_MS_WRAP, 1.0, 0.0, 0.5, 0.0))
    assert feed(decoder, imu).time == pytest.approx(position.time + 250e-6) == pytest.approx(1.50025)
    follow = M.follow_target_encode(
        uptime_ms, 0b010, 0, 0, 0.0, [1.0, 0.0, 0.0], [0, 0, 0], [1, 0, 0, 0], [0, 0, 0], [0, 0, 0], 0
    )
    assert feed(decoder, follow, LEAD).time == pytest.approx(1.5)  # the lead's clock, reduced alike


def test_vfr_hud_groundspeed_takes_the_latest_vehicle_time(feed: Callable[..., Any]) -> None:
    decoder = Decoder(SETTINGS)
    hud = M.vfr_hud_encode(0.0, 1.25, 90, 30, 0.0, 0.0)
    assert isinstance(feed(decoder, hud), Invalid)  # no vehicle time yet
    feed(decoder, attitude(4200))
    speed = feed(decoder, hud)
    assert speed == GroundSpeed(time=pytest.approx(4.2), speed=1.25)


def test_distance_sensor_cm_to_m_and_out_of_range_means_no_lead(feed: Callable[..., Any]) -> None:
    decoder = Decoder(SETTINGS)
    seen = feed(decoder, distance(900, 1234))
    assert isinstance(seen, RangeSample) and seen.lead_present
    assert seen.time == pytest.approx(0.9) and seen.distance == pytest.approx(12.34)
    assert (seen.min_distance, seen.max_distance) == (pytest.approx(0.2), pytest.approx(40.0))
    assert feed(decoder, distance(910, 4000)).distance == pytest.approx(40.0)  # at max: valid
    for cm in (4001, 19):
        far = feed(decoder, distance(920, cm))
        assert far.distance is None and not far.lead_present
    assert feed(decoder, distance(930, 500, quality=1)).distance is None  # flagged invalid
    assert feed(decoder, distance(940, 500, quality=0)).distance == pytest.approx(5.0)


def test_distance_sensor_orientation_and_id_filters(feed: Callable[..., Any]) -> None:
    decoder = Decoder(replace(SETTINGS, range_sensor_id=2))
    assert (
        feed(decoder, distance(0, 500, orientation=mavlink.MAV_SENSOR_ROTATION_PITCH_270, sensor_id=2))
        is None
    )
    assert feed(decoder, distance(0, 500, sensor_id=1)) is None
    assert feed(decoder, distance(0, 500, sensor_id=2)).distance == pytest.approx(5.0)
    assert decoder.ignored["DISTANCE_SENSOR not facing forward"] == 1
    bad = feed(decoder, distance(0, 500, low=600, high=100, sensor_id=2))
    assert isinstance(bad, Invalid) and "min_distance" in bad.reason


def test_lead_local_position_on_the_vehicle_heading_and_lead_clock(feed: Callable[..., Any]) -> None:
    decoder = Decoder(SETTINGS)
    feed(decoder, attitude(1000))
    lead = feed(decoder, local_position(77_000, 20.0, 10.0, 3.0, 1.0), LEAD)
    assert isinstance(lead, LeadSample) and lead.time == pytest.approx(77.0)
    c, s = math.cos(YAW), math.sin(YAW)
    assert lead.measurement.position == pytest.approx(20.0 * c + 10.0 * s, rel=1e-6)
    assert lead.measurement.speed == pytest.approx(3.0 * c + 1.0 * s, rel=1e-6)


def test_lead_global_position_needs_an_origin_then_lands_in_the_local_frame(feed: Callable[..., Any]) -> None:
    decoder = Decoder(SETTINGS)
    feed(decoder, attitude(0, yaw=0.0))
    lead = M.global_position_int_encode(5000, LAT0 + 1000, LON0 + 2000, 0, 0, 150, -40, 0, 0)
    early = feed(decoder, lead, LEAD)
    assert isinstance(early, Invalid) and "no origin" in early.reason
    feed(decoder, M.gps_global_origin_encode(LAT0, LON0, 0))
    assert decoder.origin == (pytest.approx(LAT0 * 1e-7), pytest.approx(LON0 * 1e-7))
    sample = feed(decoder, lead, LEAD)
    assert isinstance(sample, LeadSample) and sample.message == "GLOBAL_POSITION_INT"
    assert sample.time == pytest.approx(5.0)
    assert sample.measurement.position == pytest.approx(1000 * LOCATION_SCALING_FACTOR, rel=1e-9)
    assert sample.measurement.speed == pytest.approx(1.5)
    east_decoder = Decoder(
        replace(SETTINGS, track_heading_deg=90.0, origin_lat_deg=LAT0 * 1e-7, origin_lon_deg=LON0 * 1e-7)
    )
    east = feed(east_decoder, lead, LEAD)
    scale = math.cos(math.radians((LAT0 + 500) * 1e-7))
    assert east.measurement.position == pytest.approx(2000 * LOCATION_SCALING_FACTOR * scale, rel=1e-9)
    assert east.measurement.speed == pytest.approx(-0.4)


def test_lead_without_fix_is_invalid(feed: Callable[..., Any]) -> None:
    decoder = Decoder(replace(SETTINGS, track_heading_deg=0.0, origin_lat_deg=47.0, origin_lon_deg=8.0))
    no_fix = feed(decoder, M.global_position_int_encode(1, 0, 0, 0, 0, 0, 0, 0, 0), LEAD)
    assert isinstance(no_fix, Invalid) and "no position fix" in no_fix.reason


def test_follow_target_position_velocity_and_capabilities(feed: Callable[..., Any]) -> None:
    decoder = Decoder(
        replace(SETTINGS, track_heading_deg=0.0, origin_lat_deg=LAT0 * 1e-7, origin_lon_deg=LON0 * 1e-7)
    )
    full = M.follow_target_encode(
        9000, 0b011, LAT0 + 500, LON0, 0.0, [2.0, 0.5, 0.0], [0, 0, 0], [1, 0, 0, 0], [0, 0, 0], [0, 0, 0], 0
    )
    sample = feed(decoder, full, LEAD)
    assert isinstance(sample, LeadSample) and sample.time == pytest.approx(9.0)
    assert sample.measurement.position == pytest.approx(500 * LOCATION_SCALING_FACTOR, rel=1e-6)
    assert sample.measurement.speed == pytest.approx(2.0)
    velocity_only = M.follow_target_encode(
        9010, 0b010, 0, 0, 0.0, [1.0, 0.0, 0.0], [0, 0, 0], [1, 0, 0, 0], [0, 0, 0], [0, 0, 0], 0
    )
    sample = feed(decoder, velocity_only, LEAD)
    assert math.isnan(sample.measurement.position)
    assert sample.measurement.speed == pytest.approx(1.0)
    nothing = M.follow_target_encode(
        9020, 0b1000, 0, 0, 0.0, [0, 0, 0], [0, 0, 0], [1, 0, 0, 0], [0, 0, 0], [0, 0, 0], 0
    )
    assert isinstance(feed(decoder, nothing, LEAD), Invalid)


def test_messages_of_other_systems_and_unused_types_give_nothing(feed: Callable[..., Any]) -> None:
    decoder = Decoder(SETTINGS)
    assert feed(decoder, attitude(0), 7) is None
    assert feed(decoder, M.scaled_imu_encode(1, 1000, 0, 0, 0, 0, 0, 0, 0, 0), LEAD) is None
    assert decoder.ignored["foreign system"] == 1 and decoder.ignored["not used"] == 1
