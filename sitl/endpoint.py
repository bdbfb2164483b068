"""The MAVLink endpoint: the world and its autopilot behind one or more links, paced by a clock.

Each control period: emit the messages due (lead first, then the vehicle, whose
LOCAL_POSITION_NED ends the batch), handle input until the period ends (wall time,
or in lockstep the controller's acknowledgement of that position: sitl.clock), then
step the world with the autopilot's output. Single-threaded: `run` owns everything
but `stop`.

Lead only (`lead_only=True`), the endpoint is the lead's MAVLink system alone, on the
`ardupilot.lead_links`: the ArduPilot JSON backend steps the world and calls
`emit_period` and `poll` itself (a real autopilot is the vehicle).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from dataclasses import fields, replace
from typing import TYPE_CHECKING

from sitl.autopilot import Autopilot
from sitl.clock import LockstepClock, make_clock
from sitl.command_handlers import COMMON_COMMANDS, VEHICLE_COMMANDS
from sitl.config import SitlConfig
from sitl.counters import InputCounters
from sitl.faults import LinkFaults, SensorFaults
from sitl.handlers import Handlers, InputPolicy
from sitl.links import Link, load_signing_key
from sitl.mavlink_out import (
    LEAD_SENSED,
    LEAD_STREAMS,
    VEHICLE_ON_REQUEST,
    VEHICLE_STREAMS,
    Message,
    View,
    mavlink,
)
from sitl.param_bindings import lead_params, vehicle_params
from sitl.profile import AutopilotProfile
from sitl.streams import StreamSet
from sitl.system import EmulatedSystem
from sitl.truth import TruthPublisher
from sitl.world import World
from smlc_rover.settings import ConfigError
from smlc_rover.spin_wait import select_readable, usable_spin
from smlc_rover.world.noise import SnrNoise
from smlc_rover.world.scenarios import LeadTrajectory, get_scenario, load_lead_csv

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

log = logging.getLogger("sitl")

VEHICLE_SYSID, VEHICLE_COMPID = 1, 1
STATUSTEXT_LEN = 50
POLL_MAX = 0.1
"""The longest the loop blocks [s], so that `stop` is noticed promptly."""


def _rates(rates: DataclassInstance) -> dict[str, float]:
    """Rates by message name from a rates dataclass (field order is emission order)."""
    return {f.name.upper(): getattr(rates, f.name) for f in fields(rates)}


def make_lead(config: SitlConfig) -> tuple[LeadTrajectory, tuple[float, ...]]:
    """The lead trajectory (scenario's or CSV) and the ego's initial state."""
    scenario = get_scenario(config.scenario)
    if scenario.plant != "vehicle":
        raise ConfigError(f"scenario: {scenario.name!r} is not a vehicle scenario")
    lead = load_lead_csv(config.lead_csv) if config.lead_csv else scenario.make_lead()
    return lead, scenario.ego_initial


def make_world(config: SitlConfig, dt: float, lead: LeadTrajectory, ego_initial: tuple[float, ...]) -> World:
    """A world at t = 0 with the configured vehicle, disturbance, seeded noise and sensor faults."""
    snr = config.sensor.snr_db
    noise = SnrNoise(None if math.isinf(snr) else snr, config.seed)
    return World(
        config.vehicle,
        config.disturbance,
        lead,
        ego_initial,
        noise,
        SensorFaults(config.faults),
        dt,
    )


class Endpoint:
    """The emulated rover and its lead as MAVLink systems on the configured links."""

    def __init__(self, config: SitlConfig, lead_only: bool = False) -> None:
        self.config = config
        dt = config.clock.dt
        self.world = make_world(config, dt, *make_lead(config))
        self.link_faults = LinkFaults(config.faults, config.seed + 1)
        self.autopilot = Autopilot(config.link.override_timeout)
        self.counters = InputCounters()
        link = config.link
        policy = InputPolicy(link.gcs_sysid, link.sysid_enforce, link.throttle_channel)
        self.lead = EmulatedSystem(
            config.lead.sysid,
            config.lead.compid,
            StreamSet(_rates(config.lead.rates), dt),
            dict(LEAD_STREAMS),
            lead_params(config.lead.sysid),
            COMMON_COMMANDS,
            frozenset(LEAD_SENSED),
        )
        self.vehicle: EmulatedSystem | None = None
        identities = [(config.lead.sysid, config.lead.compid)]
        links_key, urls = "ardupilot.lead_links", config.ardupilot.lead_links
        if not lead_only:
            self.vehicle = EmulatedSystem(
                VEHICLE_SYSID,
                VEHICLE_COMPID,
                StreamSet(_rates(config.rates), dt),
                {**VEHICLE_STREAMS, **VEHICLE_ON_REQUEST},
                vehicle_params(
                    self.world, self.link_faults, policy, self.autopilot, self.counters, VEHICLE_SYSID
                ),
                VEHICLE_COMMANDS,
                frozenset({"DISTANCE_SENSOR"}),
            )
            identities.insert(0, (VEHICLE_SYSID, VEHICLE_COMPID))
            links_key, urls = "link.mavlink", link.mavlink
        self.systems = [s for s in (self.lead, self.vehicle) if s is not None]
        """Emission order: the lead first, the vehicle (whose LOCAL_POSITION_NED ends it) last."""
        self.handlers = Handlers(self, policy, self.counters, self.systems, self.vehicle)
        self.clock = make_clock(config.clock)
        self.spin = (
            usable_spin(config.clock.lockstep_spin_us / 1e6) if isinstance(self.clock, LockstepClock) else 0.0
        )
        """How long `poll` polls before it sleeps [s]: in lockstep the controller answers within
        microseconds, and waking from select costs more (smlc_rover.spin_wait); never in real time."""
        self.profile = AutopilotProfile(config.profile, config.seed + 2)
        self.clock_offset = 0.0
        """Added to simulation time in time_boot_ms (the JSON backend: physics time)."""
        self.truth = (
            TruthPublisher(config.truth) if config.truth.enabled and not lead_only else None
        )  # lead only, the JSON backend publishes the truth
        key = load_signing_key(link.signing_key) if link.signing_key else None
        self.links: list[Link] = []
        try:
            for i, url in enumerate(urls):
                self.links.append(Link(url, identities, key, i + 1, link.peer_release_timeout))
        except (OSError, ValueError, OverflowError) as exc:
            self.close()
            raise ConfigError(f"{links_key}: cannot open {url}: {exc}") from exc
        self.epoch_us = round(time.time() * 1e6)
        self._inbox: deque[tuple[Link, Message]] = deque()
        self._acknowledged = False
        self.controller_link: Link | None = None
        """The link a lockstep controller acknowledges on (latched on its first SYSTEM_TIME)."""
        self._stop = threading.Event()
        self._reported = (0, -math.inf)
        self._statustext_id = 0

    @property
    def t(self) -> float:
        """Simulation time [s]."""
        return self.world.t

    def view(self) -> View:
        """The current period as the message builders see it."""
        ap = self.autopilot
        ekf_flags, system_status = self.profile.health(self.t)
        sample = self.profile.observe(self.world.sample)
        stuck = self.world.faults.reported_accel(sample.t, sample.ego_measured[2])
        if stuck is not None:  # after the profile: its noise would unstick the reading
            sample = replace(sample, ego_measured=(*sample.ego_measured[:2], stuck))
        return View(
            sample,
            ap.armed,
            ap.mode,
            self.counters.bad_total(),
            self.epoch_us,
            self.config.home,
            self.config.sensor,
            ekf_flags,
            system_status,
            self.clock_offset,
        )

    # -- output ---------------------------------------------------------------------------

    def send(
        self,
        system: EmulatedSystem,
        msg: Message,
        link: Link | None = None,
        marker: int | None = None,
    ) -> None:
        """Queue `msg` from `system` on one link (or all), through the link faults.

        `marker`: the lockstep acknowledgement this frame asks for, once written.
        """
        t = self.t
        self._queue(system, msg, t, link, marker, self.link_faults.lossless(t))

    def _queue(
        self,
        system: EmulatedSystem,
        msg: Message,
        t: float,
        link: Link | None,
        marker: int | None,
        lossless: bool,
    ) -> None:
        """`send` at simulation time `t`; `lossless`: the link faults' `lossless(t)` (emit_period
        asks both once for the period's batch)."""
        faults = self.link_faults
        for target in (link,) if link is not None else self.links:
            if lossless or faults.passes(t):
                target.queue(system.sysid, msg, t + faults.latency, marker)

    def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_NOTICE) -> None:
        """Send STATUSTEXT from the vehicle, in MAVLink 2 chunks when longer than 50 chars.

        Lead only there is no vehicle to speak: the text is only logged (at debug level,
        since the autopilot's own traffic on the lead's link counts as foreign input).
        """
        if self.vehicle is None:
            log.debug("lead link: %s", text)
            return
        log.info("%s", text)
        chunks = [text[i : i + STATUSTEXT_LEN] for i in range(0, len(text), STATUSTEXT_LEN)]
        if len(chunks) > 1:
            self._statustext_id = self._statustext_id % 65535 + 1
        ident = self._statustext_id if len(chunks) > 1 else 0
        for seq, chunk in enumerate(chunks):
            msg = mavlink.MAVLink_statustext_message(severity, chunk.encode(), ident, seq)
            self.send(self.vehicle, msg)

    def flush(self) -> None:
        """Write what the links have released by now (simulation time)."""
        for link in self.links:
            link.flush(self.t)

    def emit_period(self) -> None:
        """Send the messages due this period (none if the profile skips it); withhold sensed
        lead data during a dropout.

        The vehicle's LOCAL_POSITION_NED is marked with its time_boot_ms: in lockstep the
        period waits for the controller to acknowledge it (if it was delivered).
        """
        for link in self.links:
            link.new_period()
        t, vehicle = self.t, self.vehicle
        view = self.view()
        visible = view.sample.lead_visible
        # A period the profile skips sends nothing (the lead's messages too, as ArduPilot
        # forwards them): what is due stays due, and in lockstep nothing new is awaited. The
        # lead-only endpoint of the JSON backend never skips: ArduPilot does that itself.
        skipped = vehicle is not None and self.profile.skips_period(t)
        due: list[tuple[EmulatedSystem, str]] = []
        heartbeat = False
        for system in () if skipped else self.systems:
            names = system.streams.due(t)
            heartbeat = heartbeat or "HEARTBEAT" in names
            due += [(system, name) for name in names if visible or name not in system.sensed]
        # Heartbeats lead the batch, the vehicle's first: a receiver that admits a system
        # only once its autopilot has proved itself then loses nothing of the first batch.
        if heartbeat:  # once a second: the other periods' batches are in order already
            due.sort(key=self._batch_rank)  # stable: the rest keeps its order
        lossless = self.link_faults.lossless(t)
        for system, name in due:
            msg = system.builders[name](view)
            ends_batch = system is vehicle and name == "LOCAL_POSITION_NED"
            self._queue(system, msg, t, None, msg.time_boot_ms if ends_batch else None, lossless)
        self._report_counters()
        self.flush()

    def _batch_rank(self, item: tuple[EmulatedSystem, str]) -> int:
        """0 for the vehicle's HEARTBEAT, 1 for the lead's, 2 for everything else."""
        system, name = item
        if name != "HEARTBEAT":
            return 2
        return 0 if system is self.vehicle else 1

    def awaited_ms(self) -> int | None:
        """The position this period must see acknowledged: the newest delivered to the
        controller's link (before it is known, to any link); None if none was delivered."""
        links = [self.controller_link] if self.controller_link is not None else self.links
        delivered = [link.delivered_ms for link in links if link.delivered_ms is not None]
        return max(delivered) if delivered else None

    def _report_counters(self) -> None:
        """A STATUSTEXT with the counters of ignored input, at most once a simulated second."""
        total = self.counters.bad_total() + self.counters.refused
        last_total, last_t = self._reported
        if total != last_total and self.t - last_t >= 1.0:
            self._reported = (total, self.t)
            summary = self.counters.summary()
            self.statustext(f"Ignored input: {summary}", mavlink.MAV_SEVERITY_WARNING)

    def _drain_events(self) -> None:
        if not self.autopilot.events:  # asked twice a period, rarely with anything in it
            return
        events, self.autopilot.events = self.autopilot.events, []
        for text in events:
            self.statustext(text)

    # -- input ----------------------------------------------------------------------------

    def acknowledge(self, link: Link, time_boot_ms: int) -> None:
        """The GCS's SYSTEM_TIME: in lockstep, the controller is done up to `time_boot_ms`.

        Only the controller's link counts: `clock.lockstep_link` (its index in
        link.mavlink), or else the link of the first acknowledgement. A ground station's
        SYSTEM_TIME on another link is no acknowledgement.
        """
        if not isinstance(self.clock, LockstepClock):
            return
        if self.controller_link is None:
            index = self.config.clock.lockstep_link
            self.controller_link = self.links[index] if index >= 0 else link
            self.clock.peer = f"system {self.handlers.policy.gcs_sysid} on {self.controller_link.url}"
        if link is not self.controller_link:
            self.counters.not_for_us += 1
            return
        self.clock.acknowledge(time_boot_ms)
        self._acknowledged = True

    def poll(self, timeout: float) -> None:
        """Read what has arrived (waiting up to `timeout` s) and handle it.

        In lockstep, handling stops at an acknowledgement; later input waits in the inbox
        for the next period, so each period sees exactly the input sent before its end.
        """
        inbox = self._inbox
        if not inbox:
            by_fd = {fd: link for link in self.links if (fd := link.fileno()) is not None}
            ready = select_readable(list(by_fd), max(0.0, timeout), self.spin)
            for fd in ready:
                link = by_fd[fd]
                inbox.extend((link, msg) for msg in link.read())
        t, faults, handle = self.t, self.link_faults, self.handlers.handle  # fixed while handling
        while inbox and not self._acknowledged:
            link, msg = inbox.popleft()
            if faults.passes(t):
                handle(link, msg)
            else:
                self.counters.fault_dropped += 1
        self._drain_events()
        self.flush()

    # -- the loop -------------------------------------------------------------------------

    def restart(self, world: World) -> None:
        """Continue with a new world from its t: fresh link faults, every stream due at once."""
        self.world = world
        self.profile.reset()
        self.link_faults = LinkFaults(self.config.faults, self.config.seed + 1)
        for system in self.systems:
            system.streams.rewind(world.t)
        self._reported = (self.counters.bad_total() + self.counters.refused, -math.inf)

    def step(self) -> None:
        """Advance the world one period with the autopilot's output (its truth is published
        once the next period's batch is out: `publish_truth`)."""
        throttle, braking = self.autopilot.output(self.t)
        self.world.step(throttle, braking)
        self._drain_events()

    def publish_truth(self) -> None:
        """Put the true state of the period just emitted on the truth channel (if enabled).

        After `emit_period`, not in `step`: in lockstep the controller then works on the
        batch while the truth is encoded and put (the same record, off the turn's path)."""
        if self.truth is not None:
            self.truth.publish(self.t, self.world.sample)

    def _finished(self) -> bool:
        duration = self.config.clock.duration
        return duration > 0 and self.t >= duration - 1e-9

    def run(self) -> None:
        """Run until `stop` or the configured duration (lockstep: from when the GCS is heard).

        Raises LockstepStalled when a lockstep controller stops acknowledging.
        """
        clock = self.clock
        if clock.lockstep:
            while not self._stop.is_set() and not self.handlers.gcs_heard:
                self.poll(POLL_MAX)
        clock.start()
        stepped = False
        while not self._stop.is_set():
            self.emit_period()
            if stepped:
                self.publish_truth()
            if self._finished():
                break
            clock.begin_period(self.awaited_ms())
            while not self._stop.is_set() and not clock.period_over():
                if clock.resend_due():
                    self._resend()
                self.poll(min(POLL_MAX, clock.remaining()))
                self._acknowledged = False  # a stale one stopped the handling: go on
            self.step()
            stepped = True

    def _resend(self) -> None:
        """Send the unacknowledged period's batch again, to the controller (or every link)."""
        for link in [self.controller_link] if self.controller_link else self.links:
            link.resend()

    def bound_urls(self) -> list[str]:
        """The links' connection strings with the ports actually bound."""
        return [link.bound_url for link in self.links]

    def stop(self) -> None:
        """Ask `run` to return (safe from another thread)."""
        self._stop.set()

    def close(self) -> None:
        """Close every link and the truth publisher."""
        for link in self.links:
            link.close()
        if self.truth is not None:
            self.truth.close()

    def __enter__(self) -> Endpoint:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
