"""`smlc-rover demo`: the SITL in lockstep, the service and a telemetry subscriber, on loopback.

Nothing to configure: free loopback ports, the scenario's settings, and a "pilot" that
arms the emulated rover in MANUAL as a ground station would. The summary's figures are
computed from the telemetry the subscriber received, not from the simulator.
"""

from __future__ import annotations

import logging
import os
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any

from smlc_rover.core.controller import ControllerConfig
from smlc_rover.service.config import ServiceConfig
from smlc_rover.settings import from_mapping, to_mapping

log = logging.getLogger("smlc_rover.demo")

DEMO_SCENARIOS = ("paper-acc", "stop-and-go", "lead-braking", "cut-in")
PILOT_SYSID, PILOT_COMPID = 255, 190
ZENOH_DEFAULT_PORT = 7447


@dataclass
class DemoResult:
    """The metrics of the run, how many samples arrived, and how fast it went."""

    metrics: dict[str, Any]
    samples: list[dict[str, Any]]
    events: list[dict[str, Any]]
    wall_s: float
    zenoh_endpoint: str


def free_port(kind: int = socket.SOCK_DGRAM, preferred: int | None = None) -> int:
    """A loopback port that is free now (the preferred one if it is)."""
    for port in ((preferred,) if preferred else ()) + (0,):
        with socket.socket(socket.AF_INET, kind) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as listeners do
            try:
                probe.bind(("127.0.0.1", port))
            except OSError:
                continue
            return probe.getsockname()[1]
    raise OSError("no free loopback port")


def demo_service_config(scenario_name: str) -> ServiceConfig:
    """The service's defaults with the scenario's spacing, controller and estimator settings."""
    from sitl.scenarios import get_scenario
    from smlc_rover.sim.config import scenario_defaults

    scenario = get_scenario(scenario_name)
    preset = scenario_defaults(scenario)
    data = to_mapping(ServiceConfig())
    if scenario.paper:  # the paper's controller, not the service's headway settings
        data["controller"] = to_mapping(ControllerConfig())
    for key in ("spacing", "controller", "estimator"):
        for sub, value in preset.get(key, {}).items():
            if isinstance(value, dict):
                data[key][sub].update(value)
            else:
                data[key][sub] = value
    # The SITL's track runs north from home; knowing it, the lead's first position (sent
    # before the rover's ATTITUDE in each period) needs no heading yet.
    data["mavlink"]["track_heading_deg"] = 0.0
    data["control"]["trigger"] = "ego_position"
    data["control"]["slew_rate"] = 0.0  # the paper's plant has no slew limit
    data["cruise"]["cap_follow"] = not scenario.paper
    data["telemetry"]["vehicle_id"] = "demo"
    return from_mapping(ServiceConfig, data)


def _arm(gcs_port: int, stop: threading.Event) -> None:
    """Arm the emulated rover (in MANUAL by default) like a pilot at a ground station."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{gcs_port}",
                                      source_system=PILOT_SYSID, source_component=PILOT_COMPID)
    try:
        while not stop.is_set():
            conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,
                                    mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            conn.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
                                       0, 1, 0, 0, 0, 0, 0, 0)
            stop.wait(0.5)
    finally:
        conn.close()


@dataclass
class RigRun:
    """What a SITL + service run left behind: telemetry received and wall time."""

    samples: list[dict[str, Any]]
    events: list[dict[str, Any]]
    wall_s: float
    zenoh_endpoint: str
    service_counters: dict[str, int]


def run_rig(config: ServiceConfig, scenario: str, duration: float, sitl_clock: list[str],
            zenoh_config: str | None = None) -> RigRun:
    """The service (in a thread) against `smlc-sitl` (a process) with a subscriber, on loopback.

    `sitl_clock` is the SITL's clock options (e.g. ["--lockstep"]); the service's MAVLink
    endpoint is rewritten to a free loopback port.
    """
    from smlc_rover.service.loop import ControlService
    from smlc_rover.telemetry.subscriber import TelemetrySubscriber
    from smlc_rover.telemetry.zconfig import consumer_config, peer_config

    mavlink_port, gcs_port = free_port(), free_port()
    endpoint = f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM, ZENOH_DEFAULT_PORT)}"
    data = to_mapping(config)
    data["mavlink"]["endpoint"] = f"udpin:127.0.0.1:{mavlink_port}"
    config = from_mapping(ServiceConfig, data)
    service = ControlService(config, zenoh_config=zenoh_config or peer_config(listen=(endpoint,)))
    service_thread = threading.Thread(target=service.run, name="smlc-service", daemon=True)
    service_thread.start()
    subscriber = TelemetrySubscriber(consumer_config((endpoint,)) if zenoh_config is None
                                     else zenoh_config, vehicle=config.telemetry.vehicle_id,
                                     prefix=config.telemetry.prefix)
    subscriber.wait_alive(config.telemetry.vehicle_id, timeout=10.0)
    sitl = subprocess.Popen(
        [sys.executable, "-m", "sitl", "--scenario", scenario, *sitl_clock,
         "--duration", str(duration), "--quiet",
         "--mavlink", f"udpin:127.0.0.1:{gcs_port}",
         "--mavlink", f"udpout:127.0.0.1:{mavlink_port}"],
        env={**os.environ, "MAVLINK20": "1"})
    pilot_stop = threading.Event()
    pilot = threading.Thread(target=_arm, args=(gcs_port, pilot_stop), daemon=True)
    start = time.monotonic()
    pilot.start()
    try:
        sitl.wait(timeout=max(60.0, duration * 2))
    finally:
        wall = time.monotonic() - start
        pilot_stop.set()
        if sitl.poll() is None:
            sitl.terminate()
            sitl.wait(timeout=5)
        service.stop()
        service_thread.join(timeout=5)
        time.sleep(0.2)  # the last samples in flight
        samples, events = subscriber.samples(), subscriber.events()
        subscriber.close()
    return RigRun(samples, events, wall, endpoint, dict(service.counters))


def run_demo(scenario: str, duration: float | None = None,
             zenoh_config: str | None = None) -> DemoResult:
    """Run the scenario in lockstep end to end; metrics from what the subscriber saw."""
    from sitl.scenarios import get_scenario
    from smlc_rover.consumers.columns import samples_to_columns
    from smlc_rover.sim.metrics import compute_metrics

    duration = duration if duration is not None else get_scenario(scenario).duration
    config = demo_service_config(scenario)
    run = run_rig(config, scenario, duration, ["--lockstep", "--lockstep-timeout", "0.5"],
                  zenoh_config)
    active = [s for s in run.samples if s["state"] == "ACTIVE" and s.get("u") is not None]
    cols = samples_to_columns(active)
    # The spacing error whatever the regime: e = gap - d0 - h v from the sampled gap and speed.
    cols["e_true"] = config.spacing.error(cols["gap"], cols["ego_v"])
    duration_seen = float(cols["t"][-1]) if active else 0.0
    metrics = compute_metrics(cols, duration_seen, run.wall_s) if active else {}
    metrics["samples_received"] = len(run.samples)
    metrics["samples_active"] = len(active)
    metrics["simulated_s"] = duration_seen
    return DemoResult(metrics, active, run.events, run.wall_s, run.zenoh_endpoint)
