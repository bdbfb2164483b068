"""The payload schema: its documented tables, encoding, and the decoders consumers rely on."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from telemetry_helpers import full_sample

from smlc_rover.telemetry.schema import (
    EVENT_FIELDS,
    EVENT_KIND_FIELDS,
    SAMPLE_FIELDS,
    SchemaError,
    UnknownSchemaError,
    decode_event,
    decode_reply,
    decode_sample,
    encode,
    json_schema,
    markdown_table,
)

REQUIRED_BY_ISSUE = (
    "time seq schema state regime lead_position lead_speed lead_accel ego_position ego_speed "
    "ego_accel gap e e_dot e_ddot s u u_c u_n throttle k alpha q step_latency_us"
).split()


def wire(**changes) -> dict:
    """A valid sample as a consumer receives it, with `changes` applied (None deletes a key)."""
    data = {"schema": "v1", "seq": 3, "vehicle": "r1", **full_sample()}
    for key, value in changes.items():
        data[key] = value
    return data


def test_schema_has_every_field_the_issues_ask_for():
    names = [f.name for f in SAMPLE_FIELDS]
    assert len(names) == len(set(names))
    assert set(REQUIRED_BY_ISSUE) <= set(names)
    for field in SAMPLE_FIELDS:
        assert field.description and field.type in {"number", "integer", "string", "boolean"}


def test_markdown_table_lists_every_field_once_in_order():
    lines = markdown_table().splitlines()
    assert lines[0] == "| field | type | unit | description |"
    rows = lines[2:]
    assert [row.split("|")[1].strip() for row in rows] == [f"`{f.name}`" for f in SAMPLE_FIELDS]
    by_name = dict(zip((f.name for f in SAMPLE_FIELDS), rows, strict=True))
    assert "| m/s |" in by_name["ego_speed"] and "number or null" in by_name["gap"]
    assert "`FAILSAFE`" in by_name["state"]


def test_encode_is_compact_json_with_null_for_non_finite():
    payload = encode(
        {
            "a": math.nan,
            "b": [math.inf, 1.5],
            "c": np.float32(0.5),
            "d": np.int64(2),
            "e": {"f": -math.inf},
            "g": (1, 2),
        }
    )
    assert b" " not in payload
    assert json.loads(payload) == {
        "a": None,
        "b": [None, 1.5],
        "c": 0.5,
        "d": 2,
        "e": {"f": None},
        "g": [1, 2],
    }


def test_decode_sample_round_trip_and_tolerates_extra_fields():
    data = wire(extra_field=1)
    assert decode_sample(encode(data)) == data
    assert decode_sample(encode(data).decode()) == data


@pytest.mark.parametrize("version", ["v2", None, 1])
def test_unknown_schema_is_refused_by_name(version):
    with pytest.raises(UnknownSchemaError, match=f"unknown telemetry schema {version!r}"):
        decode_sample(encode(wire(schema=version)))


def test_missing_schema_is_unknown():
    data = wire()
    del data["schema"]
    with pytest.raises(UnknownSchemaError, match="known: v1"):
        decode_sample(data)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"seq": 1.5}, "field 'seq' must be a integer"),
        ({"seq": True}, "field 'seq' must be a integer"),
        ({"gap": "far"}, "field 'gap' must be a number"),
        ({"gap": False}, "field 'gap' must be a number"),
        ({"state": "DRIVING"}, "field 'state' is 'DRIVING', not one of WAITING"),
        ({"time": None}, "field 'time' must not be null"),
        ({"vehicle": None}, "field 'vehicle' must not be null"),
    ],
)
def test_bad_fields_are_named(changes, message):
    with pytest.raises(SchemaError, match=message):
        decode_sample(wire(**changes))


def test_missing_field_is_named():
    data = wire()
    del data["u_n"]
    with pytest.raises(SchemaError, match="missing field 'u_n'"):
        decode_sample(data)


@pytest.mark.parametrize(
    "payload",
    [
        b"\xff\xfe",
        b"[1, 2]",
        b"not json",
        b"",
        b"[" * 100_000 + b"]" * 100_000,
        b'{"schema": ' + b"1" * 5000 + b"}",  # beyond Python's 4300-digit integer limit (red team)
    ],
)
def test_non_object_payloads_are_refused(payload):
    with pytest.raises(SchemaError, match="payload"):
        decode_sample(payload)


@pytest.mark.parametrize(
    "changes", [{"schema": "x" * 100_000}, {"state": "x" * 100_000}, {"gap": "x" * 100_000}]
)
def test_a_refusal_quotes_a_long_value_cut(changes):
    """A reason is kept and printed by consumers: a 100 KB value must not become a 100 KB line."""
    with pytest.raises(SchemaError) as refused:
        decode_sample(wire(**changes))
    assert len(str(refused.value)) < 300 and "(100002 characters)" in str(refused.value)


def test_nullable_fields_accept_null():
    nullable = {f.name: None for f in SAMPLE_FIELDS if f.nullable}
    assert {"gap", "lead_position", "k", "alpha", "q", "throttle"} <= set(nullable)
    assert decode_sample(wire(**nullable))["gap"] is None


def test_events_are_checked_per_kind():
    base = {"schema": "v1", "seq": 0, "vehicle": "r1", "time": None, "wall_time": 1.0}
    transition = {**base, "kind": "transition", "from_state": None, "to_state": "ACTIVE", "reason": "link up"}
    assert decode_event(transition) == transition
    with pytest.raises(SchemaError, match="transition event: missing field 'reason'"):
        decode_event({k: v for k, v in transition.items() if k != "reason"})
    with pytest.raises(SchemaError, match="log event: field 'level' is 'loud'"):
        decode_event({**base, "kind": "log", "level": "loud", "message": "x"})
    with pytest.raises(SchemaError, match="field 'kind' is 'party'"):
        decode_event({**base, "kind": "party"})
    assert set(EVENT_KIND_FIELDS) == {"transition", "log"}


def test_reply_needs_only_the_header():
    assert decode_reply(b'{"schema":"v1","vehicle":"r1","k":1}')["k"] == 1
    with pytest.raises(UnknownSchemaError):
        decode_reply(b'{"schema":"v0","vehicle":"r1"}')


def test_json_schema_requires_every_field_and_allows_null_where_documented():
    schema = json_schema()
    assert schema["required"] == [f.name for f in SAMPLE_FIELDS]
    assert schema["properties"]["gap"]["type"] == ["number", "null"]
    assert schema["properties"]["seq"]["type"] == "integer"
    assert schema["properties"]["state"]["enum"][0] == "WAITING"
    assert json_schema(EVENT_FIELDS, "event")["title"] == "event v1"


def test_the_telemetry_reference_has_every_table_current():
    doc = (Path(__file__).resolve().parents[2] / "docs" / "telemetry.md").read_text()
    for fields in (SAMPLE_FIELDS, EVENT_FIELDS, *EVENT_KIND_FIELDS.values()):
        assert markdown_table(fields) in doc, (
            f"a table in docs/telemetry.md is stale: paste markdown_table() of {fields[-1].name}'s"
        )
