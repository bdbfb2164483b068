"""The service against a scripted autopilot over real UDP, telemetry over real Zenoh on loopback."""

import os
import random
import threading
import time

import pytest
from service_helpers import (
    VEHICLE_ID,
    Faults,
    ScriptedVehicle,
    mavutil,
    running_service,
    service_config,
    transitions,
    wait_for,
)

from smlc_rover.service.demo import free_port
from smlc_rover.service.loop import ControlService
from smlc_rover.telemetry.schema import SAMPLE_FIELDS

STATE_TIMEOUT = 0.2
PERIOD = 0.01


def active(rig) -> bool:
    return rig.service.state.value == "ACTIVE"


def test_follows_the_lead_and_publishes_every_documented_field():
    with running_service() as rig:
        assert wait_for(lambda: active(rig), 5.0)
        assert rig.telemetry.wait_alive(VEHICLE_ID, timeout=5.0)
        assert rig.telemetry.wait_samples(200, timeout=5.0)
        sample = rig.telemetry.samples()[-1]
        assert {f.name for f in SAMPLE_FIELDS} <= set(sample)
        assert sample["state"] == "ACTIVE" and sample["regime"] == "follow"
        assert sample["gap"] == pytest.approx(sample["lead_position"] - sample["ego_position"])
        seqs = [s["seq"] for s in rig.telemetry.samples()]
        assert seqs == sorted(seqs)
        assert any(c.z != 0 for c in rig.vehicle.commands)
        status = rig.telemetry.query_status(VEHICLE_ID)
        assert status["state"] == "ACTIVE" and status["counters"]["steps"] > 0
        params = rig.telemetry.query_params(VEHICLE_ID)
        assert set(params) >= {"follow", "cruise"} and "alpha" in params["follow"]


def test_liveliness_disappears_when_the_service_stops():
    with running_service() as rig:
        assert rig.telemetry.wait_alive(VEHICLE_ID, timeout=5.0)
        rig.service.stop()
        rig.thread.join(timeout=3)
        assert rig.telemetry.wait_alive(VEHICLE_ID, present=False, timeout=5.0)


def test_link_outage_sends_zero_within_one_period_of_the_timeout_then_recovers():
    with running_service() as rig:
        assert wait_for(lambda: active(rig), 5.0)
        time.sleep(0.5)
        rig.vehicle.faults.silent = True
        time.sleep(0.05)
        last_state = rig.vehicle.last_sent_at
        assert wait_for(lambda: rig.service.state.value == "FAILSAFE", 2.0)
        time.sleep(0.1)
        after = rig.vehicle.commands_since(last_state + STATE_TIMEOUT + 2 * PERIOD)
        assert after and all(c.z == 0 for c in after)
        first_zero = next(c for c in rig.vehicle.commands_since(last_state) if c.z == 0
                          and all(d.z == 0 for d in rig.vehicle.commands_since(c.at)))
        assert first_zero.at - last_state <= STATE_TIMEOUT + 2 * PERIOD
        rig.vehicle.faults.silent = False
        assert wait_for(lambda: active(rig), 2.0)
        assert wait_for(lambda: ("ACTIVE", "FAILSAFE") in transitions(rig)
                        and ("FAILSAFE", "ACTIVE") in transitions(rig), 2.0)


def test_nan_state_is_a_failsafe_not_a_crash():
    with running_service() as rig:
        assert wait_for(lambda: active(rig), 5.0)
        rig.vehicle.faults.nan_position = True
        assert wait_for(lambda: rig.service.state.value == "FAILSAFE", 1.0)
        since = time.monotonic() + 0.05
        time.sleep(0.2)
        assert all(c.z == 0 for c in rig.vehicle.commands_since(since))
        rig.vehicle.faults.nan_position = False
        assert wait_for(lambda: active(rig), 2.0)
        reasons = [e["reason"] for e in rig.telemetry.events() if e["kind"] == "transition"]
        assert any("invalid state" in r for r in reasons)


def test_lead_dropout_falls_back_to_cruise_at_the_current_speed():
    with running_service() as rig:
        assert wait_for(lambda: active(rig) and rig.service.acc.regime == "follow", 5.0)
        time.sleep(0.5)
        rig.vehicle.faults.no_lead = True
        assert wait_for(lambda: rig.service.acc.regime == "cruise", 2.0)
        speed_at_loss = rig.vehicle.plant.state[1]  # when the service declared the lead lost
        assert rig.service.state.value == "ACTIVE"
        assert rig.service.speed_limit == pytest.approx(speed_at_loss, abs=0.05)
        assert wait_for(lambda: any(e.get("message", "").startswith("lead lost")
                                    for e in rig.telemetry.events()), 2.0)
        rig.vehicle.faults.no_lead = False
        assert wait_for(lambda: rig.service.acc.regime == "follow", 2.0)


def test_disarm_or_mode_change_stops_the_override():
    with running_service() as rig:
        assert wait_for(lambda: active(rig), 5.0)
        rig.vehicle.faults.mode = 4  # HOLD
        assert wait_for(lambda: rig.service.state.value == "STANDBY", 2.0)
        time.sleep(0.1)
        assert [c.z for c in rig.vehicle.commands[-2:]] == [0, 0x7FFF]  # zero, then release
        count = len(rig.vehicle.commands)
        time.sleep(0.3)
        assert len(rig.vehicle.commands) == count  # nothing sent in STANDBY
        rig.vehicle.faults = Faults(armed=False)
        time.sleep(0.3)
        assert rig.service.state.value == "STANDBY"


def test_hostile_traffic_is_ignored_and_counted():
    with running_service() as rig:
        assert wait_for(lambda: active(rig), 5.0)
        port = int(rig.service.config.mavlink.endpoint.rsplit(":", 1)[1])
        rng = random.Random(0)
        intruder = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=77)
        try:
            for i in range(200):
                intruder.port.sendto(os.urandom(rng.randint(1, 300)), ("127.0.0.1", port))
                intruder.mav.command_long_send(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0)
                intruder.mav.heartbeat_send(10, 3, 0, 4, 0)
                if i % 10 == 9:
                    time.sleep(0.002)  # paced: a burst would overflow the socket buffer
        finally:
            intruder.close()
        time.sleep(0.3)
        assert active(rig)
        counters = rig.service._link.counters
        # Every datagram from the intruder's own address is dropped unread (a few may be lost
        # in the kernel): junk, commands and its heartbeat alike.
        assert counters.strangers >= 540
        before = len(rig.vehicle.commands)
        assert wait_for(lambda: len(rig.vehicle.commands) > before + 10, 1.0)


def test_without_zenoh_the_service_still_controls_and_says_so(tmp_path, caplog):
    bad = tmp_path / "zenoh.json5"
    bad.write_text("{ this is not json5")
    port = free_port()
    service = ControlService(service_config(port), zenoh_config=str(bad))
    thread = threading.Thread(target=service.run, daemon=True)
    vehicle = ScriptedVehicle(port)
    with caplog.at_level("WARNING"):
        thread.start()
        vehicle.start()
        try:
            assert wait_for(lambda: service.state.value == "ACTIVE", 5.0)
            assert wait_for(lambda: sum(c.z != 0 for c in vehicle.commands) > 20, 3.0)
        finally:
            service.stop()
            thread.join(timeout=5)
            vehicle.close()
    assert any("telemetry unavailable" in r.getMessage() for r in caplog.records)
