"""Open a pymavlink connection that really speaks MAVLink 2, optionally signed.

`import smlc_rover` sets MAVLINK20=1 before pymavlink is imported (this module's package
import does it), so `mavutil.mavlink` is the v2.0 dialect; if something imported
`pymavlink.mavutil` earlier without it, opening fails here rather than silently speaking
MAVLink 1 (no signing, no extension fields).
"""

from __future__ import annotations

from pathlib import Path

from pymavlink import mavutil

from smlc_rover.mavlink.config import MavlinkSettings

SIGNING_KEY_BYTES = 32


class LinkError(RuntimeError):
    """The MAVLink link cannot be opened as configured; the message names the key or file."""


def load_signing_key(path: str) -> bytes:
    """Read a MAVLink 2 signing key: a file of exactly 32 raw bytes."""
    try:
        key = Path(path).read_bytes()
    except OSError as exc:
        raise LinkError(f"signing_key_file {path!r}: cannot read it ({exc.strerror})") from None
    if len(key) != SIGNING_KEY_BYTES:
        raise LinkError(
            f"signing_key_file {path!r}: a MAVLink 2 signing key is {SIGNING_KEY_BYTES} raw bytes, "
            f"this file has {len(key)} (make one with: head -c 32 /dev/urandom > KEYFILE)"
        )
    return key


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
        connection = mavutil.mavlink_connection(
            endpoint.device,
            baud=endpoint.number,
            source_system=settings.source_system,
            source_component=settings.source_component,
            autoreconnect=False,
            retries=0,
        )
    except ModuleNotFoundError as exc:
        raise LinkError(f"endpoint {settings.endpoint!r}: needs the {exc.name!r} package "
                        "(serial links need pyserial)") from None
    except (OSError, ValueError) as exc:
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
        connection.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=_reject_unsigned)
    return connection, endpoint.is_datagram
