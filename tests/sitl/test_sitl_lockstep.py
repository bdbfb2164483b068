"""Lockstep: one period per acknowledgement, deterministic per seed, a dead peer, sensor faults."""

from __future__ import annotations

import math
import os

import pytest
from sitl_helpers import mavlink, mavutil, until, wait_for

import sitl.endpoint
from sitl.bench import pd_throttle
from sitl.clock import LockstepStalled
from sitl.config import load_config
from sitl.endpoint import Endpoint
from sitl.lockstep_client import LockstepClient
from smlc_rover.settings import ConfigError

MULTI_CPU = len(os.sched_getaffinity(0)) > 1


def _run(start_sitl, *overrides: str, duration: float = 2.0, client_spin_us: float = 0.0):
    running = start_sitl("clock.lockstep=true", *overrides)
    client = LockstepClient(f"udpout:127.0.0.1:{running.port}", spin_us=client_spin_us)
    try:
        client.connect()
        client.arm_manual()
        return running, client.run(pd_throttle, duration)
    finally:
        client.close()


def test_same_seed_same_states_period_by_period(start_sitl) -> None:
    noisy = ("sensor.snr_db=30", "clock.lockstep_timeout=0")
    _, first = _run(start_sitl, "seed=3", *noisy)
    _, again = _run(start_sitl, "seed=3", *noisy)
    _, other = _run(start_sitl, "seed=4", *noisy)
    assert first == again
    assert first != other
    times = [round(s.t * 100) for s in first]
    assert times == list(range(times[0], times[0] + len(times)))  # no period skipped
    assert first[-1].t == 2.0 and first[-1].ego[0] > 1.0  # it drove


def test_spinning_waits_change_no_state(start_sitl) -> None:
    """Polling before sleeping changes when input is seen, never what a period sees."""
    noisy = ("seed=3", "sensor.snr_db=30", "clock.lockstep_timeout=0")
    _, sleeping = _run(start_sitl, *noisy, "clock.lockstep_spin_us=0")
    _, spinning = _run(start_sitl, *noisy, "clock.lockstep_spin_us=5000", client_spin_us=5000.0)
    assert spinning == sleeping and len(sleeping) == 201


def _endpoint_spin(*overrides: str) -> float:
    """The spin [s] of an endpoint with these overrides (closed at once)."""
    with Endpoint(load_config(None, ['link.mavlink=["udpin:127.0.0.1:0"]', *overrides])) as endpoint:
        return endpoint.spin


def test_only_lockstep_spins_and_never_on_one_cpu() -> None:
    lockstep, spin = "clock.lockstep=true", "clock.lockstep_spin_us=300"
    assert _endpoint_spin(lockstep, spin) == (300e-6 if MULTI_CPU else 0.0)
    assert _endpoint_spin(lockstep, "clock.lockstep_spin_us=0") == 0.0
    assert _endpoint_spin(spin) == 0.0  # real time never spins
    assert _endpoint_spin("clock.speedup=50", spin) == 0.0
    cpus = os.sched_getaffinity(0)
    try:
        os.sched_setaffinity(0, {min(cpus)})
        assert _endpoint_spin(lockstep, spin) == 0.0
        assert LockstepClient("udpout:127.0.0.1:9", spin_us=300.0).spin == 0.0
    finally:
        os.sched_setaffinity(0, cpus)
    assert LockstepClient("udpout:127.0.0.1:9", spin_us=300.0).spin == (300e-6 if MULTI_CPU else 0.0)
    with pytest.raises(ConfigError, match="clock.lockstep_spin_us"):
        load_config(None, ["clock.lockstep_spin_us=-1"])


@pytest.mark.parametrize("lockstep", [True, False])
def test_poll_waits_with_the_endpoint_spin(monkeypatch, lockstep: bool) -> None:
    """The endpoint's wait is spin_wait's, with its spin (0 in real time)."""
    spins: list[float] = []

    def recording(fds, timeout, spin=0.0):
        spins.append(spin)
        return []

    monkeypatch.setattr(sitl.endpoint, "select_readable", recording)
    config = load_config(
        None, ['link.mavlink=["udpin:127.0.0.1:0"]', f"clock.lockstep={str(lockstep).lower()}"]
    )
    with Endpoint(config) as endpoint:
        endpoint.poll(0.0)
    assert spins == [200e-6 if lockstep and MULTI_CPU else 0.0]


def test_lockstep_holds_at_zero_until_the_gcs_is_heard(start_sitl) -> None:
    running = start_sitl("clock.lockstep=true")
    stranger = running.client(sysid=77)  # not SYSID_MYGCS: does not start the clock
    try:
        assert until(lambda: running.endpoint.links[0].strangers_total >= 1)
        assert running.endpoint.t == 0.0
        conn = running.client()
        first = wait_for(conn, "LOCAL_POSITION_NED")
        assert first.time_boot_ms == 0
    finally:
        stranger.close()


def test_only_the_acknowledgement_ends_a_period(start_sitl) -> None:
    """Throttle commands and the wall clock never step the world: the batch is re-sent."""
    running = start_sitl("clock.lockstep=true", "clock.lockstep_resend=0.05")
    conn = running.client()
    stamps = [wait_for(conn, "LOCAL_POSITION_NED").time_boot_ms for _ in range(4)]
    assert stamps == [0, 0, 0, 0]  # re-sent, never advanced
    conn.mav.manual_control_send(1, 0, 0, 300, 0, 0)  # a throttle command is not an ack
    assert wait_for(conn, "LOCAL_POSITION_NED").time_boot_ms == 0
    conn.mav.system_time_send(0, 0)
    assert wait_for(conn, "LOCAL_POSITION_NED", where=lambda m: m.time_boot_ms > 0).time_boot_ms == 10
    assert running.endpoint.t == 0.01
    conn.mav.system_time_send(0, 0)  # a stale acknowledgement does not end t = 0.01
    assert wait_for(conn, "LOCAL_POSITION_NED").time_boot_ms == 10
    assert running.endpoint.t == 0.01


def test_a_silent_controller_ends_the_run_with_an_error_naming_it(start_sitl) -> None:
    running = start_sitl("clock.lockstep=true", "clock.lockstep_timeout=0.3", "clock.lockstep_resend=0.05")
    conn = running.client()
    wait_for(conn, "LOCAL_POSITION_NED")
    conn.mav.system_time_send(0, 0)  # alive once, then silent
    running.thread.join(10)
    assert not running.thread.is_alive()
    assert running.endpoint.t == 0.01
    [error] = running.errors
    assert isinstance(error, LockstepStalled)
    assert "system 255 on udpin:127.0.0.1:0" in str(error) and "t=0.010 s" in str(error)


def test_lead_dropout_and_nan_sensor_in_lockstep(start_sitl) -> None:
    _, states = _run(
        start_sitl,
        "faults.lead_dropouts=[[0.5, 0.6]]",
        'faults.nan_sensor="speed"',
        "faults.nan_windows=[[0.2, 0.3]]",
        duration=1.0,
    )
    by_t = {round(s.t, 2): s for s in states}
    assert by_t[0.55].lead is None and by_t[0.55].range is None
    assert by_t[0.6].lead is not None and by_t[0.6].range is not None
    assert math.isnan(by_t[0.25].ego[1]) and not math.isnan(by_t[0.25].ego[0])
    assert not math.isnan(by_t[0.3].ego[1])


def test_only_the_controllers_link_acknowledges_and_never_past_the_awaited_period(start_sitl) -> None:
    """A ground station's SYSTEM_TIME (MAVProxy sends its uptime) is no acknowledgement."""
    running = start_sitl(
        'link.mavlink=["udpin:127.0.0.1:0", "udpin:127.0.0.1:0"]',
        "clock.lockstep=true",
        "clock.lockstep_link=1",
    )
    ep = running.endpoint
    pilot = running.client()
    controller = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{ep.links[1].local_port}", source_system=255, source_component=191
    )
    try:
        controller.mav.heartbeat_send(
            mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0
        )
        assert wait_for(controller, "LOCAL_POSITION_NED").time_boot_ms == 0
        pilot.mav.system_time_send(0, 0xFFFFFFFF)  # from the pilot's link: ignored
        assert until(lambda: ep.counters.not_for_us >= 1)
        assert ep.t == 0.0
        controller.mav.system_time_send(0, 0xFFFFFFFF)  # ends t = 0 only
        assert (
            wait_for(controller, "LOCAL_POSITION_NED", where=lambda m: m.time_boot_ms > 0).time_boot_ms == 10
        )
        assert wait_for(controller, "LOCAL_POSITION_NED").time_boot_ms == 10  # re-sent: held
        assert ep.t == 0.01
    finally:
        controller.close()
        pilot.close()
