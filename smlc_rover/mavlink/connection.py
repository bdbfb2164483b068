"""Open a pymavlink connection that really speaks MAVLink 2, optionally signed.

`import smlc_rover` sets MAVLINK20=1 before pymavlink is imported (this module's package
import does it), so `mavutil.mavlink` is the v2.0 dialect; if something imported
`pymavlink.mavutil` earlier without it, opening fails here rather than silently speaking
MAVLink 1 (no signing, no extension fields).
"""

from __future__ import annotations

import errno
from pathlib import Path

from pymavlink import mavutil

from smlc_rover.mavlink.config import Endpoint, MavlinkSettings
from smlc_rover.mavlink.signing import setup_signing
from smlc_rover.mavlink.udp import PinnedUdp

SIGNING_KEY_BYTES = 32


class LinkError(RuntimeError):
    """The MAVLink link cannot be opened as configured; the message names the key or file."""


class SigningKeyError(ValueError):
    """A signing key file cannot be used; the message names the file and why."""


def read_signing_key(path: str) -> bytes:
    """A MAVLink 2 signing key from a file: 32 raw bytes, or 64 hex digits (whitespace around
    them allowed). The one key-file format of the service and the SITL."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise SigningKeyError(f"{path!r}: cannot read it ({exc.strerror})") from None
    if len(data) == SIGNING_KEY_BYTES:
        return data
    try:
        key = bytes.fromhex(data.decode("ascii").strip())
    except (UnicodeDecodeError, ValueError):
        key = b""
    if len(key) != SIGNING_KEY_BYTES:
        raise SigningKeyError(
            f"{path!r}: a MAVLink 2 signing key is {SIGNING_KEY_BYTES} raw bytes or "
            f"{2 * SIGNING_KEY_BYTES} hex digits, this file has {len(data)} bytes "
            "(make one with: head -c 32 /dev/urandom > KEYFILE)"
        )
    return key


def load_signing_key(path: str) -> bytes:
    """The service's signing key (read_signing_key), or LinkError naming signing_key_file."""
    try:
        return read_signing_key(path)
    except SigningKeyError as exc:
        raise LinkError(f"signing_key_file {exc}") from None


def require_mavlink2(connection: mavutil.mavfile | None = None) -> None:
    """Fail unless pymavlink's dialect (and the connection, if given) is MAVLink 2."""
    version = mavutil.mavlink.WIRE_PROTOCOL_VERSION
    if connection is not None:
        version = min(version, connection.WIRE_PROTOCOL_VERSION)
    if version != "2.0":
        raise LinkError(
            f"pymavlink speaks MAVLink {version}: import smlc_rover (which sets MAVLINK20=1) "
            "before anything imports pymavlink.mavutil"
        )


def _reject_unsigned(_mav: object, _msg_id: int) -> bool:
    """Signing policy: no unsigned or badly signed message is accepted (pymavlink counts them)."""
    return False


def _connect(endpoint: Endpoint, settings: MavlinkSettings) -> mavutil.mavfile:
    """The transport: an exclusively bound, single-peer socket for UDP, pymavlink's otherwise."""
    if endpoint.is_datagram:
        return PinnedUdp(
            endpoint.address,
            endpoint.number,
            endpoint.kind == "udpin",
            settings.source_system,
            settings.source_component,
        )
    return mavutil.mavlink_connection(
        endpoint.device,
        baud=endpoint.number,
        source_system=settings.source_system,
        source_component=settings.source_component,
        autoreconnect=False,
        retries=0,
    )


def open_connection(settings: MavlinkSettings) -> tuple[mavutil.mavfile, bool]:
    """Open the configured endpoint as settings.source_system/source_component.

    Returns the connection and whether its transport is datagram based. With
    signing_key_file set, outgoing messages are signed and unsigned or badly signed
    incoming ones are rejected.
    """
    require_mavlink2()
    endpoint = settings.parsed_endpoint
    key = load_signing_key(settings.signing_key_file) if settings.signing_key_file else None
    try:
        connection = _connect(endpoint, settings)
    except ModuleNotFoundError as exc:
        raise LinkError(
            f"endpoint {settings.endpoint!r}: needs the {exc.name!r} package (serial links need pyserial)"
        ) from None
    except (OSError, ValueError) as exc:
        if getattr(exc, "errno", None) == errno.EADDRINUSE:
            raise LinkError(
                f"endpoint {settings.endpoint!r}: the port is already bound by "
                "another process (another smlc-rover on this vehicle?)"
            ) from None
        raise LinkError(f"endpoint {settings.endpoint!r}: cannot open it ({exc})") from None
    # Never let pymavlink re-create its parser on the first byte it sees (that would also
    # drop the signing state); the dialect is already MAVLink 2.
    connection.first_byte = False
    try:
        require_mavlink2(connection)
    except LinkError:
        connection.close()
        raise
    if key is not None:
        setup_signing(
            connection.mav, key, sign_outgoing=True, link_id=0, allow_unsigned_callback=_reject_unsigned
        )
    return connection, endpoint.is_datagram
