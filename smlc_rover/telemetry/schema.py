"""The telemetry payload schema as data, its JSON encoding, and the validators consumers use.

Every payload is a compact JSON object carrying `schema` (the version) and `seq`
(a per-stream counter, so consumers can count loss). Within a version fields are
only ever added, never renamed or re-typed: decoders accept unknown extra fields
and refuse unknown versions. Non-finite floats are sent as null (JSON has no NaN).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

SCHEMA_VERSION = "v1"
KNOWN_VERSIONS = (SCHEMA_VERSION,)

STATES = ("WAITING", "STANDBY", "ACTIVE", "FAILSAFE")
REGIMES = ("follow", "cruise")
EVENT_KINDS = ("transition", "log")
LOG_LEVELS = ("debug", "info", "warning", "error")

FieldType = Literal["number", "integer", "string", "boolean"]


@dataclass(frozen=True, slots=True)
class Field:
    """One payload field: JSON type, unit ('' when it has none), and what it means."""

    name: str
    type: FieldType
    unit: str
    description: str
    nullable: bool = False
    choices: tuple[str, ...] = ()


def _num(name: str, unit: str, description: str) -> Field:
    """A nullable number: null when the quantity is not available in this step."""
    return Field(name, "number", unit, description, nullable=True)


_ERR_UNIT = "m or m/s"
_U_UNIT = "N"

_SCHEMA = Field("schema", "string", "", "payload schema version", choices=KNOWN_VERSIONS)
_SEQ = Field(
    "seq",
    "integer",
    "",
    "per-stream counter from 0, +1 per payload; a gap is loss, a decrease is a service restart",
)
_VEHICLE = Field("vehicle", "string", "", "vehicle id, the same as the key's vehicle chunk")

SAMPLE_FIELDS: tuple[Field, ...] = (
    _SCHEMA,
    _SEQ,
    _VEHICLE,
    Field("time", "number", "s", "vehicle timestamp of the state this step used"),
    Field("state", "string", "", "service state", choices=STATES),
    Field("regime", "string", "", "control regime (follow = spacing, cruise = speed)", choices=REGIMES),
    _num("lead_position", "m", "lead vehicle position along the track"),
    _num("lead_speed", "m/s", "lead vehicle speed"),
    _num("lead_accel", "m/s^2", "lead vehicle acceleration"),
    _num("ego_position", "m", "own position along the track"),
    _num("ego_speed", "m/s", "own speed"),
    _num("ego_accel", "m/s^2", "own acceleration"),
    _num("gap", "m", "distance to the lead; null without a lead"),
    _num("e", _ERR_UNIT, "control error: spacing error (follow, m) or speed error (cruise, m/s)"),
    _num("e_dot", f"({_ERR_UNIT})/s", "first derivative of e"),
    _num("e_ddot", f"({_ERR_UNIT})/s^2", "second derivative of e"),
    _num("s", f"({_ERR_UNIT})/s^2", "sliding surface (d/dt + lambda)^(n-1) e (eq. 12)"),
    _num("u", _U_UNIT, "control command u = u_c + u_n before saturation (eq. 1)"),
    _num("u_c", _U_UNIT, "sliding-mode part k sgn(s) (eq. 2)"),
    _num("u_n", _U_UNIT, "type-2 neuro-fuzzy part (eqs. 10-11)"),
    _num("throttle", "", "saturated command sent, in [-1, 1]; null when none is sent"),
    Field("saturated", "boolean", "", "true when u exceeded the actuator full scale", nullable=True),
    _num("k", _U_UNIT, "sliding-mode gain (eq. 3); null for controllers without it"),
    _num("alpha", "", "learning rate of the fuzzy network (eq. 23); null without it"),
    _num("q", "", "lower/upper blending weight in [0, 1] (eqs. 10, 22); null without it"),
    _num("step_latency_us", "us", "time from state received to throttle sent"),
)

EVENT_FIELDS: tuple[Field, ...] = (
    _SCHEMA,
    _SEQ,
    _VEHICLE,
    _num("time", "s", "vehicle timestamp when it happened; null before the first state"),
    Field("wall_time", "number", "s", "Unix time when the service emitted it"),
    Field("kind", "string", "", "what happened", choices=EVENT_KINDS),
)

EVENT_KIND_FIELDS: dict[str, tuple[Field, ...]] = {
    "transition": (
        Field("from_state", "string", "", "state left; null at start", nullable=True, choices=STATES),
        Field("to_state", "string", "", "state entered", choices=STATES),
        Field("reason", "string", "", "why, e.g. 'state stale for 0.21 s'"),
    ),
    "log": (
        Field("level", "string", "", "severity", choices=LOG_LEVELS),
        Field("message", "string", "", "the log line"),
    ),
}

REPLY_FIELDS: tuple[Field, ...] = (_SCHEMA, _VEHICLE)

TRUTH_FIELDS: tuple[Field, ...] = (
    Field("seq", "integer", "", "per-publisher counter from 0"),
    _VEHICLE,
    Field("time", "number", "s", "scenario time (the lead trajectory's clock, 0 when the scenario starts)"),
    Field("physics_time", "number", "s", "simulation time on the vehicle's clock (its time_boot_ms)"),
    Field("wall_time", "number", "s", "Unix time when the state was computed"),
    Field("ego_position", "number", "m", "the rover's true front bumper"),
    Field("ego_speed", "number", "m/s", "the rover's true speed"),
    Field("ego_accel", "number", "m/s^2", "the rover's true acceleration"),
    Field("lead_position", "number", "m", "the lead's true rear bumper"),
    Field("lead_speed", "number", "m/s", "the lead's true speed"),
    Field("lead_accel", "number", "m/s^2", "the lead's true acceleration"),
    Field("gap", "number", "m", "lead_position - ego_position"),
    Field("throttle", "number", "", "the throttle the plant applied, in [-1, 1] (0 while braking)"),
)
"""The simulator's truth record (`{prefix}/{vehicle}/v1/truth`, from `smlc-sitl` only): the
world as it was stepped, never a sensor's view. It carries no `schema` field; the key's
version chunk is its version."""


class SchemaError(ValueError):
    """A payload does not match the schema it claims; the message names the field."""


class UnknownSchemaError(SchemaError):
    """A payload carries a schema version this code does not know."""


_PLAIN_TYPES = frozenset({str, int, bool, type(None)})
"""Types `_finite` passes through on an exact type test: most of a sample's values are these
or a float, and the isinstance checks below (Mapping is an ABC) cost several times more."""


def _finite(value: Any) -> Any:
    """`value` with non-finite floats replaced by None and numpy scalars made plain, recursively."""
    kind = type(value)
    if kind is float:
        return value if math.isfinite(value) else None
    if kind in _PLAIN_TYPES:
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    if hasattr(value, "tolist"):
        return _finite(value.tolist())
    return value


_ENCODER = json.JSONEncoder(separators=(",", ":"), default=str)
"""One encoder for every payload: json.dumps with arguments builds a new one per call."""


def encode(payload: Mapping[str, Any]) -> bytes:
    """Compact UTF-8 JSON for `payload`, with NaN and infinities as null."""
    return _ENCODER.encode(_finite(payload)).encode()


def _parse(payload: bytes | str | Mapping[str, Any]) -> dict[str, Any]:
    """A JSON object from raw bytes, text or an already decoded mapping."""
    if isinstance(payload, Mapping):
        return dict(payload)
    try:
        data = json.loads(payload)
    except (ValueError, RecursionError) as exc:  # bad UTF-8 or JSON, an integer of > 4300 digits
        raise SchemaError(f"payload is not JSON (or nested too deep): {shown(exc)}") from exc
    if not isinstance(data, dict):
        raise SchemaError(f"payload must be a JSON object, got {type(data).__name__}")
    return data


SHOWN_MAX = 80
"""Characters of a refused value quoted in its error: a payload's values are the sender's,
and a reason is kept and printed (a 100 KB value must not become a 100 KB log line)."""


def cut(text: str) -> str:
    """`text`, cut to SHOWN_MAX characters (saying how long it was)."""
    return text if len(text) <= SHOWN_MAX else f"{text[:SHOWN_MAX]}... ({len(text)} characters)"


def shown(value: Any) -> str:
    """repr(value), cut to SHOWN_MAX characters."""
    return cut(repr(value))


def _check_version(data: Mapping[str, Any]) -> None:
    """Raise UnknownSchemaError unless `data['schema']` is a version this code knows."""
    version = data.get("schema")
    if version not in KNOWN_VERSIONS:
        known = ", ".join(KNOWN_VERSIONS)
        raise UnknownSchemaError(f"unknown telemetry schema {shown(version)} (known: {known})")


_JSON_TYPES: dict[str, tuple[type, ...]] = {
    "number": (int, float),
    "integer": (int,),
    "string": (str,),
    "boolean": (bool,),
}


def _check_field(data: Mapping[str, Any], field: Field, where: str) -> None:
    """Raise SchemaError if `field` is missing from `data` or has the wrong type or value."""
    if field.name not in data:
        raise SchemaError(f"{where}: missing field {field.name!r}")
    value = data[field.name]
    if value is None:
        if not field.nullable:
            raise SchemaError(f"{where}: field {field.name!r} must not be null")
        return
    wrong_bool = isinstance(value, bool) and field.type != "boolean"
    if wrong_bool or not isinstance(value, _JSON_TYPES[field.type]):
        raise SchemaError(f"{where}: field {field.name!r} must be a {field.type}, got {shown(value)}")
    if field.choices and value not in field.choices:
        options = ", ".join(field.choices)
        raise SchemaError(f"{where}: field {field.name!r} is {shown(value)}, not one of {options}")


def _validate(
    payload: bytes | str | Mapping[str, Any], fields: Sequence[Field], where: str
) -> dict[str, Any]:
    """Parse `payload`, check its version and every field in `fields`, and return it."""
    data = _parse(payload)
    _check_version(data)
    for field in fields:
        _check_field(data, field, where)
    return data


def decode_sample(payload: bytes | str | Mapping[str, Any]) -> dict[str, Any]:
    """A validated telemetry sample; raises UnknownSchemaError or SchemaError naming the fault."""
    return _validate(payload, SAMPLE_FIELDS, "telemetry sample")


def decode_event(payload: bytes | str | Mapping[str, Any]) -> dict[str, Any]:
    """A validated event, including the fields its `kind` requires."""
    data = _validate(payload, EVENT_FIELDS, "event")
    for field in EVENT_KIND_FIELDS[data["kind"]]:
        _check_field(data, field, f"{data['kind']} event")
    return data


def decode_reply(payload: bytes | str | Mapping[str, Any]) -> dict[str, Any]:
    """A validated status or params reply (header fields; the rest is service-defined)."""
    return _validate(payload, REPLY_FIELDS, "query reply")


def decode_truth(payload: bytes | str | Mapping[str, Any]) -> dict[str, Any]:
    """A validated truth record; raises SchemaError naming the fault."""
    data = _parse(payload)
    for field in TRUTH_FIELDS:
        _check_field(data, field, "truth record")
    return data


def _type_label(field: Field) -> str:
    """The JSON type of `field` as the README shows it."""
    return f"{field.type} or null" if field.nullable else field.type


def _description(field: Field) -> str:
    """The description of `field`, with its allowed values when it has a fixed set."""
    if not field.choices:
        return field.description
    return f"{field.description}: " + ", ".join(f"`{c}`" for c in field.choices)


def markdown_table(fields: Sequence[Field] = SAMPLE_FIELDS) -> str:
    """The fields as a Markdown table (field, type, unit, description), for the README."""
    rows = ["| field | type | unit | description |", "|---|---|---|---|"]
    rows += [f"| `{f.name}` | {_type_label(f)} | {f.unit} | {_description(f)} |" for f in fields]
    return "\n".join(rows) + "\n"


def json_schema(
    fields: Sequence[Field] = SAMPLE_FIELDS, title: str = "smlc telemetry sample"
) -> dict[str, Any]:
    """A JSON Schema (draft 2020-12) of the fields, for recorders such as MCAP JSON channels."""
    properties: dict[str, Any] = {}
    for f in fields:
        prop: dict[str, Any] = {
            "type": [f.type, "null"] if f.nullable else f.type,
            "description": f.description,
        }
        if f.choices:
            prop["enum"] = [*f.choices, None] if f.nullable else list(f.choices)
        properties[f.name] = prop
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": f"{title} {SCHEMA_VERSION}",
        "type": "object",
        "properties": properties,
        "required": [f.name for f in fields],
    }
