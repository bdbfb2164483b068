"""The MAVLink edge of the service: a typed facade over pymavlink.

`VehicleLink` opens the link (MAVLink 2, optional signing), exchanges heartbeats, requests
message rates, drains and decodes what arrives into typed samples (`messages`), and sends
the throttle as MANUAL_CONTROL or RC_CHANNELS_OVERRIDE (`commands`).
"""

from smlc_rover.mavlink.config import Endpoint, MavlinkSettings, parse_endpoint
from smlc_rover.mavlink.connection import LinkError, load_signing_key
from smlc_rover.mavlink.intervals import IntervalResult
from smlc_rover.mavlink.link import Event, LinkCounters, VehicleLink
from smlc_rover.mavlink.messages import (
    EgoSample,
    EstimatorReport,
    GroundSpeed,
    Invalid,
    LeadSample,
    RangeSample,
    RoverMode,
    Sample,
    TimedMeasurement,
    VehicleStatus,
)

__all__ = [
    "EgoSample",
    "Endpoint",
    "EstimatorReport",
    "Event",
    "GroundSpeed",
    "IntervalResult",
    "Invalid",
    "LeadSample",
    "LinkCounters",
    "LinkError",
    "MavlinkSettings",
    "RangeSample",
    "RoverMode",
    "Sample",
    "TimedMeasurement",
    "VehicleLink",
    "VehicleStatus",
    "load_signing_key",
    "parse_endpoint",
]
