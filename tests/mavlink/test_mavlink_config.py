"""Connection strings, settings validation, signing keys and the MAVLink 2 guard."""

from __future__ import annotations

import socket
from pathlib import Path
from types import SimpleNamespace

import pytest

from smlc_rover.mavlink import (
    Endpoint,
    LinkError,
    MavlinkSettings,
    load_signing_key,
    parse_endpoint,
)
from smlc_rover.mavlink.connection import open_connection, require_mavlink2
from smlc_rover.ports import free_port
from smlc_rover.settings import ConfigError, from_mapping


@pytest.mark.parametrize(
    ("text", "endpoint", "device"),
    [
        ("udpin:0.0.0.0:14551", Endpoint("udpin", "0.0.0.0", 14551), "udpin:0.0.0.0:14551"),
        ("udp:127.0.0.1:14550", Endpoint("udpin", "127.0.0.1", 14550), "udpin:127.0.0.1:14550"),
        ("udpout:10.0.0.2:14550", Endpoint("udpout", "10.0.0.2", 14550), "udpout:10.0.0.2:14550"),
        ("tcp:127.0.0.1:5760", Endpoint("tcp", "127.0.0.1", 5760), "tcp:127.0.0.1:5760"),
        ("tcpin:0.0.0.0:5760", Endpoint("tcpin", "0.0.0.0", 5760), "tcpin:0.0.0.0:5760"),
        ("serial:/dev/ttyACM0:921600", Endpoint("serial", "/dev/ttyACM0", 921600), "/dev/ttyACM0"),
        ("serial:/dev/serial0", Endpoint("serial", "/dev/serial0", 115200), "/dev/serial0"),
    ],
)
def test_parse_endpoint(text: str, endpoint: Endpoint, device: str) -> None:
    parsed = parse_endpoint(text)
    assert parsed == endpoint and parsed.device == device
    assert parsed.is_datagram == text.startswith("udp")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "is not KIND:ADDRESS"),
        ("udpin", "is not KIND:ADDRESS"),
        ("udpin:127.0.0.1", "expected udpin:HOST:PORT"),
        ("udpin::14550", "expected udpin:HOST:PORT"),
        ("udpin:127.0.0.1:port", "port 'port' is not a positive integer"),
        ("udpout:127.0.0.1:0", "port '0' is not a positive integer"),  # udpin may bind 0
        ("tcp:127.0.0.1:70000", "port 70000 is above 65535"),
        ("zigbee:1:2", "unknown kind 'zigbee'"),
        ("serial::57600", "serial needs a device"),
    ],
)
def test_malformed_endpoints_say_what_is_wrong(text: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        parse_endpoint(text)


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"endpoint": "udpin:host"}, "mavlink.endpoint: 'udpin:host': expected udpin:HOST:PORT"),
        ({"source_system": 0}, "mavlink.source_system: must be in 1..255, got 0"),
        ({"vehicle_system": 255}, "mavlink.vehicle_system: must differ from source_system"),
        ({"lead_system": 1}, "mavlink.lead_system: must differ"),
        ({"rc_throttle_channel": 19}, "mavlink.rc_throttle_channel: must be in 1..18"),
        ({"rc_pwm_trim": 2100}, "mavlink.rc_pwm_trim: need 800 <= rc_pwm_min"),
        ({"throttle_output": "set_attitude_target"}, "mavlink.throttle_output: 'set_attitude_target'"),
        ({"origin_lat_deg": 47.0}, "mavlink.origin_lat_deg: set origin_lat_deg and origin_lon_deg"),
        ({"heading_max_age": 0.0}, "mavlink.heading_max_age: must be finite and in 0.001..60 s, got 0"),
        ({"sysid": 3}, "unknown key mavlink.sysid"),
    ],
)
def test_settings_errors_name_the_key(table: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError) as error:
        from_mapping(MavlinkSettings, table, "mavlink")
    assert message in str(error.value)


def test_signing_key_file_must_exist_and_hold_32_bytes_or_64_hex_digits(tmp_path: Path) -> None:
    missing = tmp_path / "missing.key"
    with pytest.raises(LinkError, match=r"signing_key_file '.*missing\.key': cannot read it"):
        load_signing_key(str(missing))
    short = tmp_path / "short.key"
    short.write_bytes(b"x" * 31)
    with pytest.raises(
        LinkError,
        match=r"short\.key'.*32 raw bytes or 64 hex digits, this file "
        "has 31 bytes",
    ):
        load_signing_key(str(short))
    good = tmp_path / "good.key"
    good.write_bytes(bytes(range(32)))
    assert load_signing_key(str(good)) == bytes(range(32))
    hexed = tmp_path / "hex.key"
    hexed.write_text(bytes(range(32)).hex() + "\n")
    assert load_signing_key(str(hexed)) == bytes(range(32))
    hexed.write_text("zz" * 32)
    with pytest.raises(LinkError, match="64 hex digits"):
        load_signing_key(str(hexed))


def test_missing_key_file_fails_the_open(tmp_path: Path) -> None:
    settings = MavlinkSettings(endpoint="udpin:127.0.0.1:0", signing_key_file=str(tmp_path / "none.key"))
    with pytest.raises(LinkError, match="none.key"):
        open_connection(settings)


def test_unreachable_tcp_endpoint_fails_clearly() -> None:
    settings = MavlinkSettings(endpoint=f"tcp:127.0.0.1:{free_port(socket.SOCK_STREAM)}")
    with pytest.raises(LinkError, match=r"endpoint 'tcp:127\.0\.0\.1:\d+': cannot open it"):
        open_connection(settings)


def test_open_gives_a_mavlink2_connection() -> None:
    connection, datagram = open_connection(MavlinkSettings(endpoint="udpin:127.0.0.1:0"))
    try:
        assert datagram and connection.WIRE_PROTOCOL_VERSION == "2.0"
        assert connection.mav.srcSystem == 255 and connection.mav.srcComponent == 191
    finally:
        connection.close()


def test_mavlink1_connection_is_refused() -> None:
    require_mavlink2()
    with pytest.raises(LinkError, match="pymavlink speaks MAVLink 1.0: import smlc_rover"):
        require_mavlink2(SimpleNamespace(WIRE_PROTOCOL_VERSION="1.0"))
