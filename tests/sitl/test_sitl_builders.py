"""The SITL's message builders give wire.Fields whose frames are those of pymavlink's messages
of the same values, over 2 s of an autopilot-profile run with a NaN speed window."""

from __future__ import annotations

import io

import pytest

from sitl.config import load_config
from sitl.endpoint import Endpoint
from sitl.lockstep_client import LockstepClient
from sitl.mavlink_out import LEAD_STREAMS, VEHICLE_ON_REQUEST, VEHICLE_STREAMS, home_position, mavlink
from smlc_rover.mavlink import wire

BUILDERS = {**VEHICLE_STREAMS, **VEHICLE_ON_REQUEST, "HOME_POSITION": home_position}
LEAD_BUILDERS = {f"lead {name}": builder for name, builder in LEAD_STREAMS.items()}


def pymavlink_frame(mav: mavlink.MAVLink, msg: object) -> bytes:
    data = msg.pack(mav)  # type: ignore[attr-defined]
    mav.seq = (mav.seq + 1) % 256
    return data


@pytest.mark.parametrize("name", [*BUILDERS, *LEAD_BUILDERS])
def test_builder_frames_equal_pymavlink(name: str) -> None:
    build = {**BUILDERS, **LEAD_BUILDERS}[name]
    config = load_config(
        None,
        [
            'link.mavlink=["udpin:127.0.0.1:0"]',
            'profile.kind="autopilot"',
            "sensor.range_max=20.0",
            'faults.nan_sensor="speed"',
            "faults.nan_windows=[[0.5, 0.6]]",
        ],
    )
    lean, reference = (mavlink.MAVLink(io.BytesIO(), 1, 1) for _ in range(2))
    kinds = set()
    with Endpoint(config) as endpoint:
        for _ in range(200):
            view = endpoint.view()
            msg = build(view)
            kinds.add(type(msg))
            plain = msg.message() if isinstance(msg, wire.Fields) else msg
            assert wire.frame(lean, msg) == pymavlink_frame(reference, plain)
            endpoint.step()
    assert kinds == (
        {mavlink.MAVLink_autopilot_version_message} if name == "AUTOPILOT_VERSION" else {wire.Fields}
    )


def test_lockstep_client_answers_with_pymavlinks_frames() -> None:
    client = LockstepClient("udpout:127.0.0.1:9")  # never sends here: frames only
    reference = mavlink.MAVLink(io.BytesIO(), 255, 190)
    try:
        for throttle, answered_ms in ((-2.0, 0), (-0.5, 10), (0.0, 20), (0.1234, 65530), (3.0, 2**31)):
            client._answered_ms = answered_ms
            mav = client.conn.mav
            got = wire.frame(mav, client._throttle_message(throttle)) + wire.frame(
                mav, client._acknowledgement()
            )
            z = round(max(-1.0, min(1.0, throttle)) * 1000.0)
            want = pymavlink_frame(reference, reference.manual_control_encode(1, 0, 0, z, 0, 0))
            want += pymavlink_frame(reference, reference.system_time_encode(0, answered_ms))
            assert got == want
    finally:
        client.close()
