"""Key expressions: layout, validation of prefix and vehicle id, and parsing received keys."""

from __future__ import annotations

import pytest
import zenoh

from smlc_rover.telemetry.keys import (
    KeyExprError,
    subscription_keys,
    vehicle_keys,
    vehicle_of,
)


def test_keys_share_one_prefix_vehicle_and_version():
    keys = vehicle_keys("fleet/site-a", "rover1")
    assert keys.telemetry == "fleet/site-a/rover1/v1/telemetry"
    assert keys.event == "fleet/site-a/rover1/v1/event"
    assert keys.status == "fleet/site-a/rover1/v1/status"
    assert keys.params == "fleet/site-a/rover1/v1/params"
    assert keys.alive == "fleet/site-a/rover1/v1/alive"
    for key in (keys.telemetry, keys.event, keys.status, keys.params, keys.alive):
        assert str(zenoh.KeyExpr(key)) == key


def test_subscription_keys_accept_a_vehicle_wildcard():
    assert subscription_keys("smlc").telemetry == "smlc/*/v1/telemetry"
    assert subscription_keys("smlc", "r2").alive == "smlc/r2/v1/alive"
    assert zenoh.KeyExpr(subscription_keys("smlc").alive).intersects(
        zenoh.KeyExpr(vehicle_keys("smlc", "r9").alive)
    )


@pytest.mark.parametrize(
    ("prefix", "message"),
    [
        ("", "non-empty"),
        ("/smlc", "must not start or end with '/'"),
        ("smlc/", "must not start or end with '/'"),
        ("a//b", "empty chunk"),
        ("a/*", r"contains '\*'"),
        ("a/**", r"contains '\*'"),
        ("a/$x", r"contains '\$'"),
        ("a?b", r"contains '\?'"),
        ("a#b", "contains '#'"),
        ("my fleet", "whitespace"),
        ("@admin/x", "reserved by Zenoh"),
    ],
)
def test_bad_prefixes_are_refused_with_the_reason(prefix, message):
    with pytest.raises(KeyExprError, match=f"telemetry prefix.*{message}"):
        vehicle_keys(prefix, "rover1")


@pytest.mark.parametrize(
    ("vehicle", "message"),
    [
        ("", "non-empty"),
        ("a/b", "single key chunk"),
        ("*", r"contains '\*'"),
        ("r$1", r"contains '\$'"),
        ("r 1", "whitespace"),
    ],
)
def test_bad_vehicle_ids_are_refused_with_the_reason(vehicle, message):
    with pytest.raises(KeyExprError, match=f"vehicle id.*{message}"):
        vehicle_keys("smlc", vehicle)


def test_vehicle_of_parses_the_vehicle_chunk():
    assert vehicle_of("fleet/a", "fleet/a/rover3/v1/alive") == "rover3"
    with pytest.raises(KeyExprError, match="not under telemetry prefix 'fleet/a'"):
        vehicle_of("fleet/a", "fleet/b/rover3/v1/alive")
