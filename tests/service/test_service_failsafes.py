"""The service against a scripted autopilot over real UDP, telemetry over real Zenoh on loopback."""

import math
import os
import random
import threading
import time

import pytest
from service_helpers import (
    VEHICLE_ID,
    Faults,
    ScriptedVehicle,
    bound_port,
    mavutil,
    running_service,
    service_config,
    transitions,
    wait_for,
)

from smlc_rover.service.loop import ControlService
from smlc_rover.telemetry.schema import SAMPLE_FIELDS

STATE_TIMEOUT = 0.2
PERIOD = 0.01
LOADED_SLACK = 0.1
"""How late [s] a loaded 2-core runner may be to notice the timeout and send (idle: 2 periods)."""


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


def driving(rig, commands: int = 50) -> bool:
    """Wait until the service is ACTIVE and has sent `commands` more non-zero throttles."""
    if not wait_for(lambda: active(rig), 5.0):
        return False
    before = sum(c.z != 0 for c in rig.vehicle.commands)
    return wait_for(lambda: sum(c.z != 0 for c in rig.vehicle.commands) >= before + commands, 5.0)


@pytest.mark.realtime
def test_link_outage_sends_zero_within_one_period_of_the_timeout_then_recovers():
    with running_service() as rig:
        assert driving(rig)
        rig.vehicle.faults.silent = True
        # The vehicle thread has seen the fault once a period passes without a send.
        assert wait_for(lambda: time.monotonic() - rig.vehicle.last_sent_at > 2 * PERIOD, 2.0)
        last_state = rig.vehicle.last_sent_at
        assert wait_for(lambda: rig.service.state.value == "FAILSAFE", 2.0)
        deadline = last_state + STATE_TIMEOUT + LOADED_SLACK
        assert wait_for(lambda: rig.vehicle.commands_since(deadline + 5 * PERIOD), 2.0)
        after = rig.vehicle.commands_since(deadline)
        assert after and all(c.z == 0 for c in after)
        first_zero = next(
            c
            for c in rig.vehicle.commands_since(last_state)
            if c.z == 0 and all(d.z == 0 for d in rig.vehicle.commands_since(c.at))
        )
        assert first_zero.at - last_state <= STATE_TIMEOUT + LOADED_SLACK
        rig.vehicle.faults.silent = False
        assert wait_for(lambda: active(rig), 2.0)
        assert wait_for(
            lambda: ("ACTIVE", "FAILSAFE") in transitions(rig) and ("FAILSAFE", "ACTIVE") in transitions(rig),
            2.0,
        )


def test_nan_state_is_a_failsafe_not_a_crash():
    with running_service() as rig:
        assert wait_for(lambda: active(rig), 5.0)
        rig.vehicle.faults.nan_position = True
        assert wait_for(lambda: rig.service.state.value == "FAILSAFE", 1.0)
        since = time.monotonic()
        assert wait_for(lambda: len(rig.vehicle.commands_since(since)) >= 10, 2.0)
        assert all(c.z == 0 for c in rig.vehicle.commands_since(since))
        rig.vehicle.faults.nan_position = False
        assert wait_for(lambda: active(rig), 2.0)
        reasons = [e["reason"] for e in rig.telemetry.events() if e["kind"] == "transition"]
        assert any("invalid state" in r for r in reasons)


def test_lead_dropout_falls_back_to_cruise_at_the_current_speed():
    with running_service() as rig:
        assert wait_for(lambda: active(rig) and rig.service.acc.regime == "follow", 5.0)
        assert driving(rig)
        rig.vehicle.faults.no_lead = True
        assert wait_for(lambda: rig.service.acc.regime == "cruise", 2.0)
        speed_at_loss = rig.vehicle.plant.state[1]  # when the service declared the lead lost
        assert rig.service.state.value == "ACTIVE"
        assert rig.service.speed_limit == pytest.approx(speed_at_loss, abs=0.05)
        assert wait_for(
            lambda: any(e.get("message", "").startswith("lead lost") for e in rig.telemetry.events()), 2.0
        )
        rig.vehicle.faults.no_lead = False
        assert wait_for(lambda: rig.service.acc.regime == "follow", 2.0)


def test_disarm_or_mode_change_stops_the_override():
    with running_service() as rig:
        assert wait_for(lambda: active(rig), 5.0)
        rig.vehicle.faults.mode = 4  # HOLD
        assert wait_for(lambda: rig.service.state.value == "STANDBY", 2.0)
        assert wait_for(lambda: [c.z for c in rig.vehicle.commands[-2:]] == [0, 0x7FFF], 1.0)
        count = len(rig.vehicle.commands)  # zero, then release; then nothing in STANDBY:
        assert rig.vehicle.wait_states(30)
        assert len(rig.vehicle.commands) == count
        rig.vehicle.faults = Faults(armed=False)
        assert rig.vehicle.wait_states(30)
        assert rig.service.state.value == "STANDBY"


def test_a_vehicle_that_is_not_an_ardupilot_rover_is_never_driven():
    """Mode 0 is MANUAL on ArduPilot Rover only (a copter's is STABILIZE): a heartbeat of
    another vehicle type, armed in mode 0, stops the override and gets no throttle."""
    with running_service() as rig:
        assert wait_for(lambda: active(rig), 5.0)
        rig.vehicle.faults.vehicle_type = mavutil.mavlink.MAV_TYPE_QUADROTOR
        assert wait_for(lambda: rig.service.state.value == "STANDBY", 2.0)
        assert wait_for(lambda: [c.z for c in rig.vehicle.commands[-2:]] == [0, 0x7FFF], 1.0)
        count = len(rig.vehicle.commands)
        assert rig.vehicle.wait_states(30)
        assert len(rig.vehicle.commands) == count and rig.service.state.value == "STANDBY"
        assert wait_for(lambda: ("ACTIVE", "STANDBY") in transitions(rig), 2.0)
        (event,) = [e for e in rig.telemetry.events() if e.get("to_state") == "STANDBY"]
        reason = "vehicle is MAV_TYPE_QUADROTOR on MAV_AUTOPILOT_ARDUPILOTMEGA, not ArduPilot Rover"
        assert event["reason"] == f"{reason}: never driven"


def test_hostile_traffic_is_ignored_and_counted():
    with running_service() as rig:
        assert wait_for(lambda: active(rig), 5.0)
        port = bound_port(rig.service)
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
        # Every datagram from the intruder's own address is dropped unread (a few may be lost
        # in the kernel): junk, commands and its heartbeat alike.
        assert wait_for(lambda: rig.service.link.counters.strangers >= 540, 3.0)
        assert active(rig)
        before = len(rig.vehicle.commands)
        assert wait_for(lambda: len(rig.vehicle.commands) > before + 10, 1.0)


def test_without_zenoh_the_service_still_controls_and_says_so(tmp_path, caplog):
    bad = tmp_path / "zenoh.json5"
    bad.write_text("{ this is not json5")
    service = ControlService(service_config(0), zenoh_config=str(bad))
    thread = threading.Thread(target=service.run, daemon=True)
    with caplog.at_level("WARNING"):
        thread.start()
        vehicle = ScriptedVehicle(bound_port(service)).start()
        try:
            assert wait_for(lambda: service.state.value == "ACTIVE", 5.0)
            assert wait_for(lambda: sum(c.z != 0 for c in vehicle.commands) > 20, 3.0)
        finally:
            service.stop()
            thread.join(timeout=5)
            vehicle.close()
    assert any("telemetry unavailable" in r.getMessage() for r in caplog.records)


def test_the_telemetry_history_is_configured_from_the_service_config():
    overrides = ("telemetry.sample_cache=7", "telemetry.event_cache=9", "telemetry.heartbeat_s=0.25")
    with running_service(*overrides) as rig:
        assert rig.service.started.wait(10)
        history = rig.service.telemetry.history
        assert (history.sample_cache, history.event_cache, history.heartbeat_s) == (7, 9, 0.25)


def test_the_query_limit_is_configured_from_the_service_config():
    with running_service("telemetry.max_queries_per_s=7") as rig:
        assert rig.service.started.wait(10)
        assert rig.service.telemetry.query_limit.rate == 7.0


def test_a_lead_lost_for_blind_cruise_seconds_brings_the_rover_to_a_stop():
    with running_service("failsafe.blind_cruise=1") as rig:
        assert wait_for(lambda: active(rig) and rig.service.acc.regime == "follow", 5.0)
        assert driving(rig)
        rig.vehicle.faults.no_lead = True
        assert wait_for(lambda: rig.service.speed_limit == 0.0, 5.0)
        assert wait_for(lambda: any("stopping" in e.get("message", "") for e in rig.telemetry.events()), 2.0)
        assert wait_for(lambda: abs(rig.vehicle.plant.state[1]) < 0.05, 20.0)  # it stopped
        assert rig.service.state.value == "ACTIVE"
        rig.vehicle.faults.no_lead = False  # seen again (far ahead now: cruise catches up)
        assert wait_for(lambda: rig.service.speed_limit == math.inf, 3.0)

        def lead_events() -> list[str]:
            return [
                e["message"]
                for e in rig.telemetry.events()
                if e.get("kind") == "log" and "lead" in e.get("message", "")
            ]

        assert wait_for(lambda: lead_events()[-1] == "lead acquired", 3.0), lead_events()


HIGHRES_IMU = mavutil.mavlink.MAVLINK_MSG_ID_HIGHRES_IMU
SCALED_IMU = mavutil.mavlink.MAVLINK_MSG_ID_SCALED_IMU


def test_the_service_asks_for_one_imu_message_and_falls_back_when_it_is_refused():
    """Both IMU messages at the control rate would bring every acceleration twice: the
    service asks for HIGHRES_IMU, and for SCALED_IMU only once the vehicle refuses it."""
    with running_service() as rig:
        assert wait_for(lambda: rig.service.counters["intervals_accepted"] >= 3, 10.0)
        assert HIGHRES_IMU in rig.vehicle.rates_requested
        assert SCALED_IMU not in rig.vehicle.rates_requested
    with running_service(faults=Faults(refused_rates=frozenset({HIGHRES_IMU}))) as rig:
        assert wait_for(lambda: SCALED_IMU in rig.vehicle.rates_requested, 10.0)
        requested = rig.vehicle.rates_requested
        assert requested.index(HIGHRES_IMU) < requested.index(SCALED_IMU)
        assert wait_for(lambda: active(rig), 10.0)


def test_a_wrap_of_time_boot_ms_beside_highres_imu_costs_one_short_recovery():
    """ArduPilot's time_boot_ms (uint32 ms) wraps after 49.7 days of uptime, HIGHRES_IMU's
    time_usec (uint64) does not. Red team: the ego track then took every later position as
    "already covered", and the service flapped ACTIVE <-> FAILSAFE ~4.7 times a second for
    good. Now a wrap is one sender restart: at most one short FAILSAFE, then ACTIVE."""
    wrap_after = 600  # state periods (6 s at 100 Hz): time to get ACTIVE first
    with running_service(uptime_ms=2**32 - wrap_after * 10) as rig:
        vehicle, counters = rig.vehicle, rig.service.counters
        assert wait_for(lambda: rig.service.state.value == "ACTIVE", 20.0)
        assert vehicle.states_sent < wrap_after - 100, "too slow to get ACTIVE before the wrap"
        assert wait_for(lambda: vehicle.states_sent >= wrap_after - 50, 20.0)
        failsafes = counters["entered_failsafe"]
        assert wait_for(lambda: vehicle.states_sent >= wrap_after + 100, 20.0)  # 1 s after the wrap
        assert rig.service.state.value == "ACTIVE"
        recovered = counters["entered_failsafe"]
        assert recovered - failsafes <= 1
        assert wait_for(lambda: vehicle.states_sent >= wrap_after + 400, 20.0)  # 3 s more
        assert counters["entered_failsafe"] == recovered  # the unfixed service flapped ~14 times
        assert rig.service.state.value == "ACTIVE"
