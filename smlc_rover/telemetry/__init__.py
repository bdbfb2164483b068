"""Zenoh telemetry of the service: sample schema, key expressions, publisher and consumer."""

from smlc_rover.telemetry.keys import KeyExprError, VehicleKeys, subscription_keys, vehicle_keys
from smlc_rover.telemetry.publisher import Telemetry
from smlc_rover.telemetry.schema import (
    SAMPLE_FIELDS,
    SCHEMA_VERSION,
    SchemaError,
    UnknownSchemaError,
    decode_event,
    decode_sample,
)
from smlc_rover.telemetry.subscriber import QueryFailed, TelemetrySubscriber

__all__ = [
    "SAMPLE_FIELDS",
    "SCHEMA_VERSION",
    "KeyExprError",
    "QueryFailed",
    "SchemaError",
    "Telemetry",
    "TelemetrySubscriber",
    "UnknownSchemaError",
    "VehicleKeys",
    "decode_event",
    "decode_sample",
    "subscription_keys",
    "vehicle_keys",
]
