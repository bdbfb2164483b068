"""Names and JSON schemas of the consumers' channels (MCAP recordings and the Foxglove bridge)."""

from __future__ import annotations

import json
from typing import Any

from smlc_rover.telemetry.schema import (
    EVENT_FIELDS,
    EVENT_KIND_FIELDS,
    SCHEMA_VERSION,
    TRUTH_FIELDS,
    json_schema,
)

SCHEMA_ENCODING = "jsonschema"
MESSAGE_ENCODING = "json"
SAMPLE_SCHEMA_NAME = f"smlc.telemetry.sample.{SCHEMA_VERSION}"
EVENT_SCHEMA_NAME = f"smlc.telemetry.event.{SCHEMA_VERSION}"
TRUTH_SCHEMA_NAME = f"smlc.sitl.truth.{SCHEMA_VERSION}"


def event_json_schema() -> dict[str, Any]:
    """The event schema: common fields required, each kind's own fields optional."""
    schema = json_schema(EVENT_FIELDS, title="smlc telemetry event")
    for kind, fields in EVENT_KIND_FIELDS.items():
        extra = json_schema(fields)["properties"]
        for prop in extra.values():
            prop["description"] = f"({kind}) {prop['description']}"
        schema["properties"].update(extra)
    return schema


def truth_json_schema() -> dict[str, Any]:
    """The simulator's truth record."""
    return json_schema(TRUTH_FIELDS, title="smlc-sitl truth record")


def schema_bytes(schema: dict[str, Any]) -> bytes:
    """A JSON schema as the bytes a channel's schema record carries."""
    return json.dumps(schema, separators=(",", ":")).encode()
