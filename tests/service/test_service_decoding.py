"""The service decodes only the messages it reads, as its config chooses them (lead.source,
autopilot.ekf_flags), over real UDP on loopback; every message received is still counted."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager

import pytest
from service_helpers import bound_port, mavutil, service_config, wait_for

from smlc_rover.core.estimator import EstimatorConfig
from smlc_rover.mavlink import EgoSample, EstimatorReport, LeadSample, RangeSample, VehicleStatus
from smlc_rover.service.autopilot_health import AutopilotConfig
from smlc_rover.service.config import JumpGate
from smlc_rover.service.loop import ControlService
from smlc_rover.service.vehicle_state import VehicleState

mavlink = mavutil.mavlink


def vehicle_state(lead_from_range: bool, ekf_flags: int) -> VehicleState:
    return VehicleState(
        EstimatorConfig(),
        1,
        1,
        lead_from_range,
        0.2,
        JumpGate(2.0, 5.0),
        autopilot=AutopilotConfig(ekf_flags=ekf_flags),
    )


def test_the_samples_read_follow_the_lead_source_and_the_ekf_gate() -> None:
    common = {VehicleStatus, EgoSample}
    assert vehicle_state(False, 0).reads == common | {LeadSample}
    assert vehicle_state(True, 0).reads == common | {RangeSample}
    assert vehicle_state(False, 27).reads == common | {LeadSample, EstimatorReport}


@contextmanager
def service(*overrides: str) -> Iterator[ControlService]:
    """The service in a thread on a free loopback port, telemetry off."""
    svc = ControlService(service_config(0, "telemetry.enabled=false", *overrides))
    thread = threading.Thread(target=svc.run, daemon=True)
    thread.start()
    try:
        yield svc
    finally:
        svc.stop()
        thread.join(timeout=5)


@pytest.mark.parametrize(
    ("source", "invalid", "not_used"),
    [("mavlink", 2, 1), ("range", 1, 2)],
)
def test_the_lead_source_chooses_what_is_decoded(source: str, invalid: int, not_used: int) -> None:
    """One DISTANCE_SENSOR and two lead GLOBAL_POSITION_INTs (routed by the autopilot), each
    invalid if decoded: the lead's are decoded with a MAVLink lead, the sensor's with a range
    lead, and the others are counted received and "not used", never invalid."""
    with service(f'lead.source="{source}"') as svc:
        port = bound_port(svc)
        vehicle = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
        lead = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)
        try:
            vehicle.mav.heartbeat_send(10, 3, 0, 0, 4)  # an ArduPilot rover: the link pins it
            assert wait_for(lambda: svc.link.peer is not None, 5.0)
            vehicle.mav.distance_sensor_send(10, 500, 100, 300, 0, 0, 0, 0)  # min > max
            for ms in (10, 20):  # latitude beyond the pole
                msg = lead.global_position_int_encode(ms, 2_000_000_000, 0, 0, 0, 0, 0, 0, 0)
                vehicle.port.sendto(bytes(msg.pack(lead)), ("127.0.0.1", port))
            link = svc.link
            assert wait_for(lambda: link.counters.received.get("GLOBAL_POSITION_INT") == 2, 5.0)
            counters = link.counters
            assert counters.received["DISTANCE_SENSOR"] == 1
            assert (counters.invalid_samples, counters.ignored.get("not used")) == (invalid, not_used)
        finally:
            vehicle.close()
