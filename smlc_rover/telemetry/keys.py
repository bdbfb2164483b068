"""Zenoh key expressions of a vehicle's telemetry, under one prefix and a schema version chunk.

Layout: `{prefix}/{vehicle}/{version}/{telemetry|event|status|params|alive}`. The
prefix may have several chunks; the vehicle id is exactly one chunk. Published
keys never contain wildcards; subscribers may use `*` in place of the vehicle.
"""

from __future__ import annotations

from dataclasses import dataclass

from smlc_rover.telemetry.schema import SCHEMA_VERSION

DEFAULT_PREFIX = "smlc"
WILDCARD_VEHICLE = "*"
_FORBIDDEN = "*$?#"


class KeyExprError(ValueError):
    """A prefix or vehicle id cannot be used in a Zenoh key expression; the message says why."""


def _check_chunks(text: str, what: str) -> list[str]:
    """Split `text` on `/` and reject what Zenoh or this layout does not allow, naming `what`."""
    if not isinstance(text, str) or not text:
        raise KeyExprError(f"{what} must be a non-empty string, got {text!r}")
    if text.startswith("/") or text.endswith("/"):
        raise KeyExprError(f"{what} {text!r} must not start or end with '/'")
    chunks = text.split("/")
    for chunk in chunks:
        if not chunk:
            raise KeyExprError(f"{what} {text!r} has an empty chunk ('//')")
        bad = sorted({c for c in chunk if c in _FORBIDDEN or c.isspace()})
        if bad:
            shown = " ".join(repr(c) for c in bad)
            raise KeyExprError(
                f"{what} {text!r} contains {shown}: wildcards (* $ ? #) and whitespace are not allowed"
            )
        if chunk.startswith("@"):
            raise KeyExprError(f"{what} {text!r}: chunks starting with '@' are reserved by Zenoh")
    return chunks


def validate_prefix(prefix: str) -> str:
    """Return `prefix` if it is a valid key prefix (one or more chunks), else raise KeyExprError."""
    _check_chunks(prefix, "telemetry prefix")
    return prefix


def validate_vehicle_id(vehicle: str) -> str:
    """Return `vehicle` if it is a valid vehicle id (exactly one chunk), else raise KeyExprError."""
    if len(_check_chunks(vehicle, "vehicle id")) != 1:
        raise KeyExprError(f"vehicle id {vehicle!r} must be a single key chunk (no '/')")
    return vehicle


def _leaf(name: str, doc: str) -> property:
    """A read-only property giving `{base}/{name}`."""
    return property(lambda keys: f"{keys.base}/{name}", doc=doc)


@dataclass(frozen=True, slots=True)
class VehicleKeys:
    """The key expressions of one vehicle (or of all, when vehicle is `*`)."""

    prefix: str
    vehicle: str
    version: str = SCHEMA_VERSION

    @property
    def base(self) -> str:
        """`{prefix}/{vehicle}/{version}`: the common part of every key."""
        return f"{self.prefix}/{self.vehicle}/{self.version}"

    telemetry = _leaf("telemetry", "Per-step controller samples.")
    event = _leaf("event", "State transitions and log events.")
    status = _leaf("status", "Queryable: service state, counters, version, config summary.")
    params = _leaf("params", "Queryable: learned controller parameters.")
    alive = _leaf("alive", "Liveliness token, present while the service runs.")
    truth = _leaf("truth", "The simulator's true state (smlc-sitl with truth.enabled), never a vehicle's.")


def vehicle_keys(prefix: str, vehicle: str) -> VehicleKeys:
    """Keys for publishing as `vehicle` under `prefix`; both are validated (no wildcards)."""
    return VehicleKeys(validate_prefix(prefix), validate_vehicle_id(vehicle))


def subscription_keys(prefix: str, vehicle: str = WILDCARD_VEHICLE) -> VehicleKeys:
    """Keys for subscribing to one vehicle, or to every vehicle under `prefix` with `*`."""
    if vehicle == WILDCARD_VEHICLE:
        return VehicleKeys(validate_prefix(prefix), WILDCARD_VEHICLE)
    return vehicle_keys(prefix, vehicle)


def vehicle_of(prefix: str, key: str) -> str:
    """The vehicle id chunk of a received `key` under `prefix`, or raise KeyExprError."""
    head = f"{prefix}/"
    rest = str(key)
    if not rest.startswith(head) or "/" not in rest[len(head) :]:
        raise KeyExprError(f"key {rest!r} is not under telemetry prefix {prefix!r}")
    return rest[len(head) :].split("/", 1)[0]
