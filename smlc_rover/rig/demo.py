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
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

from smlc_rover.core.controller import ControllerConfig
from smlc_rover.ports import free_port
from smlc_rover.rig.truth_tap import TruthRecord, TruthTap
from smlc_rover.service.config import ServiceConfig
from smlc_rover.settings import updated

if TYPE_CHECKING:
    from smlc_rover.service.loop import ControlService
    from smlc_rover.telemetry.subscriber import TelemetrySubscriber

log = logging.getLogger("smlc_rover.demo")

DEMO_PROFILES = ("autopilot", "ideal")
"""The SITL's profiles (`sitl.profile.kind`): the first is the demo's default."""
PILOT_SYSID, PILOT_COMPID = 255, 190
ZENOH_DEFAULT_PORT = 7447
PAPER_MIN_GAP = -1.0
"""failsafe.min_gap [m] for the paper's scenarios, as config/rover-ardupilot.toml has it."""
DEMO_SITL_SPIN_US = 500.0
"""How long the demo's SITL polls for the service's turn before it sleeps
(`clock.lockstep_spin_us`); the service polls as long for the SITL's (its
`control.lockstep_spin_us`). Both polls yield the CPU (spin_wait), so the service process's
other threads (telemetry, Zenoh, the subscriber) still get the second core. Medians of 3 on
the 2-core VM at a load of ~1.5: 3.4 s with neither polling, 2.7 s with both at 500 us."""
DEMO_STREAMS_OFF = ("rates.global_position_int=0", "rates.distance_sensor=0")
"""The vehicle's streams the demo's service never reads (its lead comes over MAVLink, its
position from LOCAL_POSITION_NED), switched off as a companion's port on a rover would have
them (ArduPilot's SRn_ rates are per port): 2 of the 7 frames of every period, which both
sides built or decoded for nothing (the demo's telemetry is bit-identical without them)."""
TRUTH_BURST = 10
"""Truth records the SITL puts at once (`truth.burst`) when only `run_rig`'s tap hears them:
it reads them at the end of the run, so one wake-up of Zenoh's sender and of the tap's
receiver per 10 records instead of per record costs nothing (~200 us of CPU a period less in
the demo). On a network of the caller's (`zenoh_config`) a live consumer may pair samples
with the truth as both arrive (`smlc-rover record`): there each record goes out at once."""


@dataclass
class DemoResult:
    """The metrics of the run, how many samples arrived, and how fast it went."""

    metrics: dict[str, Any]
    samples: list[dict[str, Any]]
    events: list[dict[str, Any]]
    wall_s: float
    zenoh_endpoint: str


def demo_service_config(scenario_name: str, profile: str = "ideal") -> ServiceConfig:
    """The service's defaults with the scenario's spacing, controller and estimator settings.

    profile "autopilot" (the SITL reports its state as an autopilot does, `sitl.profile`)
    adds the settings against sensor noise (core/presets.py) and predicts the ego estimate
    over the profile's estimate lag (`alignment.ego_delay`), as config/rover-ardupilot.toml
    does for ArduPilot; "ideal" keeps the paper's and the scenarios' settings as they are.
    """
    from sitl.config import ProfileConfig
    from smlc_rover.core.estimator import EstimatorConfig
    from smlc_rover.core.presets import (
        NOISY_SENSORS_ESTIMATOR,
        NOISY_SENSORS_HEADWAY_SMLC,
        NOISY_SENSORS_SMLC,
        headway_controller,
    )
    from smlc_rover.sim.config import scenario_defaults
    from smlc_rover.world.scenarios import get_scenario

    if profile not in DEMO_PROFILES:
        raise ValueError(f"profile: {profile!r} is not one of {', '.join(DEMO_PROFILES)}")
    scenario = get_scenario(scenario_name)
    preset = scenario_defaults(scenario)
    # The ideal settings (the paper's controller, or the headway settings on ideal data), on
    # which the profile's settings against noise are laid (the service's defaults have both).
    base = ServiceConfig()
    base = replace(
        base,
        controller=ControllerConfig() if scenario.paper else headway_controller(),
        cruise=replace(base.cruise, controller=headway_controller()),
        estimator=EstimatorConfig(),
    )
    config = updated(
        base, {key: preset[key] for key in ("spacing", "controller", "estimator") if key in preset}
    )
    if profile == "autopilot":
        follow = NOISY_SENSORS_SMLC if scenario.paper else NOISY_SENSORS_HEADWAY_SMLC
        config = updated(
            config,
            {
                "controller": {"smlc": follow},
                "cruise": {"controller": {"smlc": NOISY_SENSORS_SMLC}},
                "estimator": NOISY_SENSORS_ESTIMATOR,
                "alignment": {"ego_delay": ProfileConfig().estimate_lag},
            },
        )
    return replace(
        config,
        # The SITL's track runs north from home; knowing it, the lead's first position (sent
        # before the rover's ATTITUDE in each period) needs no heading yet.
        mavlink=replace(config.mavlink, track_heading_deg=0.0),
        control=replace(config.control, trigger="lockstep", slew_rate=0.0),  # no slew in the paper
        cruise=replace(config.cruise, cap_follow=not scenario.paper),
        # The lead is the paper's reference point (h = d0 = 0): it may be passed.
        failsafe=replace(config.failsafe, min_gap=PAPER_MIN_GAP) if scenario.paper else config.failsafe,
        telemetry=replace(config.telemetry, vehicle_id="demo"),
    )


class RigError(RuntimeError):
    """The rig could not run: a piece did not start or the run did not finish; says which."""


def arm_as_pilot(gcs_url: str, timeout: float = 10.0, arm: bool = True) -> None:
    """Arm the emulated rover (in MANUAL by default) as a pilot at a ground station would.

    ARM (DISARM with `arm` false) is re-sent every 0.5 s until its COMMAND_ACK arrives. A
    lockstep SITL holds at t = 0 until it hears the GCS id, and the pilot speaks first, so
    the rover is armed (or not) before the first period whatever the machine's load.
    """
    from pymavlink import mavutil

    mavlink = mavutil.mavlink
    host, port = gcs_url.rsplit(":", 2)[1:]
    conn = mavutil.mavlink_connection(
        f"udpout:{host}:{port}", source_system=PILOT_SYSID, source_component=PILOT_COMPID
    )
    deadline = time.monotonic() + timeout
    try:
        while time.monotonic() < deadline:
            conn.mav.command_long_send(
                1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, int(arm), 0, 0, 0, 0, 0, 0
            )
            ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
            if ack is not None and ack.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
                if ack.result != mavlink.MAV_RESULT_ACCEPTED:
                    raise RigError(f"the SITL refused ARM_DISARM {int(arm)} (MAV_RESULT {ack.result})")
                return
    finally:
        conn.close()
    raise RigError(f"no COMMAND_ACK to ARM_DISARM from the SITL at {gcs_url} within {timeout:g} s")


@dataclass
class RigRun:
    """What a SITL + service run left behind: telemetry received and wall time."""

    samples: list[dict[str, Any]]
    events: list[dict[str, Any]]
    wall_s: float
    zenoh_endpoint: str
    service_counters: dict[str, int]
    telemetry: dict[str, int]
    link_sent: dict[str, int]
    """MAVLink messages the service sent, by type."""
    truth: list[TruthRecord] = field(default_factory=list)
    """The SITL's truth records (`run_rig(..., truth_period=...)`), oldest first."""


def _wait(condition: Callable[[], bool], timeout: float, what: str) -> None:
    """Wait for `condition` (polling every 5 ms), or raise RigError naming `what`."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise RigError(f"{what} within {timeout:g} s")
        time.sleep(0.005)


def _start_sitl(
    scenario: str, duration: float, sitl_clock: list[str], service_port: int, sitl_set: Sequence[str] = ()
) -> tuple[subprocess.Popen[str], str]:
    """`smlc-sitl` sending to the service's port; its READY line names its GCS port."""
    sitl = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sitl",
            "--scenario",
            scenario,
            *sitl_clock,
            "--duration",
            str(duration),
            "--quiet",
            "--ready",
            "--mavlink",
            "udpin:127.0.0.1:0",  # the pilot's
            "--mavlink",
            f"udpout:127.0.0.1:{service_port}",
            "--set",
            "clock.lockstep_link=1",  # only the service acknowledges periods
            *(arg for item in sitl_set for arg in ("--set", item)),
        ],
        env={**os.environ, "MAVLINK20": "1"},
        stdout=subprocess.PIPE,
        text=True,
    )
    assert sitl.stdout is not None
    words = sitl.stdout.readline().split()
    if words[:1] != ["READY"] or len(words) < 2:
        sitl.kill()
        sitl.wait()
        raise RigError(f"smlc-sitl did not start (exit {sitl.poll()})")
    return sitl, words[1]


class Rig:
    """The rig's pieces, running: the service (a thread), its subscriber, the SITL (a process).

    Made by `open_rig`; a caller either waits for the SITL to finish (`run_rig`) or polls
    it while draining the subscriber in batches (`smlc_rover.sim.soak`).
    """

    def __init__(
        self,
        service: ControlService,
        thread: threading.Thread,
        subscriber: TelemetrySubscriber,
        endpoint: str,
    ) -> None:
        self.service, self.thread, self.subscriber, self.endpoint = service, thread, subscriber, endpoint
        self.sitl: subprocess.Popen[str] | None = None
        self.start = time.monotonic()
        """When the SITL's run began (the pilot had armed), on the monotonic clock."""

    def wait_sitl(self, timeout: float) -> int | None:
        """The SITL's exit status, or None if it is still running after `timeout` s."""
        assert self.sitl is not None
        try:
            return self.sitl.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None

    def stop(self) -> None:
        """Kill a SITL still running, then stop the service (idempotent)."""
        if self.sitl is not None and self.sitl.poll() is None:
            self.sitl.kill()
            self.sitl.wait()
        self.service.stop()
        self.thread.join(timeout=10)

    def published(self) -> int:
        """Samples and events the service has published so far."""
        telemetry = self.service.telemetry
        return telemetry.stats().get("published", 0) if telemetry is not None else 0

    def wait_received(self, received: Callable[[], int], timeout: float = 10.0) -> None:
        """Wait until `received()` counts everything the service has published so far."""
        published = self.published()
        _wait(
            lambda: received() >= published,
            timeout,
            "the subscriber did not receive everything the service published",
        )


@contextmanager
def open_rig(
    config: ServiceConfig,
    scenario: str,
    duration: float,
    sitl_clock: list[str],
    zenoh_config: str | None = None,
    arm: bool = True,
    sitl_set: Sequence[str] = (),
) -> Iterator[Rig]:
    """Start the service (in a thread), a subscriber and `smlc-sitl`, on loopback; yield the rig.

    `sitl_clock` is the SITL's clock options (["--lockstep"], or [] for real time);
    `sitl_set` more `--set KEY=VALUE` for it. Without `arm` the pilot only says hello and
    the rover stays disarmed (the service in STANDBY). Every step waits on an event, never
    on a fixed sleep: the service's link is bound (port 0) and a subscriber matches its
    keys before the SITL starts; the pilot arms before the SITL's first period. On leaving,
    a SITL still running is killed, the service stopped and the subscriber closed.
    """
    from smlc_rover.service.loop import ControlService
    from smlc_rover.telemetry.subscriber import TelemetrySubscriber
    from smlc_rover.telemetry.zconfig import consumer_config, peer_config

    endpoint = f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM, ZENOH_DEFAULT_PORT)}"
    config = replace(config, mavlink=replace(config.mavlink, endpoint="udpin:127.0.0.1:0"))
    service = ControlService(config, zenoh_config=zenoh_config or peer_config(listen=(endpoint,)))
    service_thread = threading.Thread(target=service.run, name="smlc-service", daemon=True)
    service_thread.start()
    subscriber = TelemetrySubscriber(
        consumer_config((endpoint,)) if zenoh_config is None else zenoh_config,
        vehicle=config.telemetry.vehicle_id,
        prefix=config.telemetry.prefix,
    )
    rig = Rig(service, service_thread, subscriber, endpoint)
    try:
        _wait(
            lambda: service.started.is_set() or not service_thread.is_alive(),
            10.0,
            "the service did not start",
        )
        link, telemetry = service.link, service.telemetry
        if link is None or link.local_address is None:
            raise RigError("the service could not open its MAVLink link")
        if config.telemetry.enabled:
            _wait(
                lambda: telemetry is not None and telemetry.subscribed(),
                10.0,
                "no telemetry subscriber matched the service's keys",
            )
        rig.sitl, gcs_url = _start_sitl(scenario, duration, sitl_clock, link.local_address[1], sitl_set)
        arm_as_pilot(gcs_url, arm=arm)
        rig.start = time.monotonic()
        yield rig
    finally:
        try:
            rig.stop()
        finally:
            subscriber.close()


def run_rig(
    config: ServiceConfig,
    scenario: str,
    duration: float,
    sitl_clock: list[str],
    zenoh_config: str | None = None,
    arm: bool = True,
    sitl_set: Sequence[str] = (),
    truth_period: float | None = None,
) -> RigRun:
    """The service against `smlc-sitl` with a subscriber (`open_rig`), keeping everything.

    The run ends when the SITL has run `duration` and everything the service published
    has arrived. In lockstep the telemetry is the same on every run. With `truth_period`
    the SITL publishes its truth that often (scenario seconds) and the run keeps it.
    """
    period = truth_period or 0.0
    tap = TruthTap(config.telemetry.prefix, config.telemetry.vehicle_id) if period > 0 else None
    from smlc_rover.telemetry.zconfig import connect_endpoints

    also = connect_endpoints(zenoh_config)  # a recorder on the service's router hears the truth too
    burst = 1 if also else TRUTH_BURST
    truth_set = tap.sitl_settings(period, also, burst) if tap is not None else []
    try:
        with open_rig(
            config, scenario, duration, sitl_clock, zenoh_config, arm, [*sitl_set, *truth_set]
        ) as rig:
            code = rig.wait_sitl(max(60.0, duration * 4))
            wall = time.monotonic() - rig.start
            if code is None:
                raise RigError(f"smlc-sitl did not finish {duration:g} s of {scenario}")
            if code != 0:
                raise RigError(f"smlc-sitl exited with {code}")
            subscriber = rig.subscriber
            received = lambda: len(subscriber.samples()) + len(subscriber.events())  # noqa: E731
            rig.wait_received(received)  # the service alive: a sample lost in transit is recovered
            rig.stop()
            rig.wait_received(received)  # and what it sent on stopping
            if tap is not None and not tap.wait_last(duration - period / 2, timeout=10.0):
                raise RigError(f"the SITL's truth did not arrive up to t = {duration:g} s")
            samples, events = subscriber.samples(), subscriber.events()
            service = rig.service
            stats = service.telemetry.stats() if service.telemetry is not None else {}
            link_sent = service.link.counters.sent if service.link is not None else {}
            truth = tap.take() if tap is not None else []
            return RigRun(
                samples, events, wall, rig.endpoint, dict(service.counters), stats, link_sent, truth
            )
    finally:
        if tap is not None:
            tap.close()


def run_demo(
    scenario: str,
    duration: float | None = None,
    zenoh_config: str | None = None,
    profile: str = DEMO_PROFILES[0],
) -> DemoResult:
    """Run the scenario in lockstep end to end; metrics from what the subscriber saw, and
    the true ones (`true_*`) from the SITL's truth channel beside them."""
    from smlc_rover.consumers.columns import samples_to_columns
    from smlc_rover.sim.metrics import compute_metrics
    from smlc_rover.world.scenarios import get_scenario

    duration = duration if duration is not None else get_scenario(scenario).duration
    config = demo_service_config(scenario, profile)
    sitl_set = [
        f"profile.kind={profile}",
        f"clock.lockstep_spin_us={DEMO_SITL_SPIN_US}",
        *DEMO_STREAMS_OFF,
    ]
    run = run_rig(
        config,
        scenario,
        duration,
        ["--lockstep"],
        zenoh_config,
        sitl_set=sitl_set,
        truth_period=config.control.period,
    )
    active = [s for s in run.samples if s["state"] == "ACTIVE" and s.get("u") is not None]
    cols = samples_to_columns(active)
    # compute_metrics reads its error from the column "e_true" (simulate's true error); here
    # it is the service's belief, whatever the regime: e = gap - d0 - h v from the samples.
    error: Callable[..., Any] = config.spacing.error  # typed for floats, broadcast over columns
    cols["e_true"] = error(cols["gap"], cols["ego_v"])
    duration_seen = float(cols["t"][-1]) if active else 0.0
    metrics = compute_metrics(cols, duration_seen, run.wall_s) if active else {}
    metrics.update(truth_metrics(run.truth, cols, error, duration_seen))
    metrics["profile"] = profile
    metrics["samples_received"] = len(run.samples)
    metrics["samples_dropped"] = run.telemetry.get("dropped", 0)
    metrics["samples_active"] = len(active)
    metrics["simulated_s"] = duration_seen
    return DemoResult(metrics, active, run.events, run.wall_s, run.zenoh_endpoint)


def truth_metrics(
    truth: Sequence[TruthRecord], cols: dict[str, Any], error: Callable[..., Any], duration: float
) -> dict[str, Any]:
    """The true spacing error (from the truth alone) over the late window (t >= duration / 3,
    as `compute_metrics`), the smallest true gap, and the believed error (`cols["e_true"]`,
    see run_demo) against the true one at each sample's own time stamp (the SITL's clock is
    the truth's)."""
    import numpy as np

    if not truth or not len(cols.get("t", ())):
        return {
            "true_rms_error_late": None,
            "true_max_abs_error_late": None,
            "true_min_gap_m": None,
            "belief_vs_truth_rms_late": None,
            "truth_records": len(truth),
        }
    t = np.array([r.time for r in truth])
    e_true = error(np.array([r.gap for r in truth]), np.array([r.ego_speed for r in truth]))
    late = t >= duration / 3.0
    believed_late = cols["t"] >= duration / 3.0
    difference = cols["e_true"][believed_late] - np.interp(cols["t"][believed_late], t, e_true)
    return {
        "true_rms_error_late": float(np.sqrt(np.mean(e_true[late] ** 2))),
        "true_max_abs_error_late": float(np.max(np.abs(e_true[late]))),
        "true_min_gap_m": float(min(r.gap for r in truth)),
        "belief_vs_truth_rms_late": float(np.sqrt(np.mean(difference**2))),
        "truth_records": len(truth),
    }
