"""The long-running service: MAVLink state in, SMLC throttle out, Zenoh telemetry, systemd notify.

The loop is single-threaded: it waits on the link, drains and decodes what arrived,
and on each control step (schedule.StepSchedule) estimates, decides the state (the pure
states.decide, then policy's recovery hold and delivery watch), computes and sends the
throttle (the pure core's AdaptiveCruise, on the lead policy.LeadLoss lets through), then
publishes a telemetry sample (handed to the telemetry thread, never waiting for the
network). checkpoint.Checkpointer keeps the learned state on disk.
"""

from __future__ import annotations

import gc
import json
import logging
import math
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

from pymavlink import mavutil

from smlc_rover import __version__
from smlc_rover.core.acc import AccStep, AdaptiveCruise
from smlc_rover.core.types import Kinematics
from smlc_rover.mavlink import EgoSample, IntervalResult, Invalid, LinkError, RoverMode, VehicleLink
from smlc_rover.service.autopilot_health import RateWatch
from smlc_rover.service.checkpoint import Checkpointer
from smlc_rover.service.clocks import MonotonicClock, ServiceClock, VehicleClock
from smlc_rover.service.config import ServiceConfig
from smlc_rover.service.instance import (
    InstanceError,
    InstanceLock,
    holder_of,
    lock_directory,
    port_holder,
)
from smlc_rover.service.latency import LatencyHistogram
from smlc_rover.service.policy import DeliveryWatch, HoldRequests, LeadLoss, RecoveryHold
from smlc_rover.service.schedule import Periodic, StepSchedule
from smlc_rover.service.sdnotify import SdNotifier
from smlc_rover.service.states import Decision, State, decide
from smlc_rover.service.vehicle_state import Snapshot, VehicleState
from smlc_rover.spin_wait import usable_spin
from smlc_rover.telemetry import Telemetry
from smlc_rover.telemetry.history import PublisherHistory

log = logging.getLogger("smlc_rover.service")
mavlink = mavutil.mavlink

SENDING_STATES = (State.ACTIVE, State.FAILSAFE)
Publication = tuple[Snapshot, AccStep | None, float | None, float]
"""A step's telemetry: its snapshot, ACC step, throttle sent and latency [us] (`_publish`)."""
SNAPSHOT_REFRESH_STEPS = 10  # status and params answers are refreshed every 10 steps


IMU_MESSAGES = (mavlink.MAVLINK_MSG_ID_HIGHRES_IMU, mavlink.MAVLINK_MSG_ID_SCALED_IMU)
"""Where the acceleration comes from, preferred first: HIGHRES_IMU (m/s^2 as floats) is only
in ArduPilot builds for boards with more than 1 MB of flash; SCALED_IMU (mG) is in all."""


def requested_rates(config: ServiceConfig, imu: int = IMU_MESSAGES[0]) -> dict[int, float]:
    """The message rates [Hz] the service asks the vehicle for, the acceleration from `imu`
    (one IMU message: both at the control rate would bring every acceleration twice)."""
    rate = config.control.rate_hz
    rates = {
        mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: rate,
        imu: rate,
        mavlink.MAVLINK_MSG_ID_ATTITUDE: min(rate, 50.0),
    }
    if config.lead.source == "range":
        rates[mavlink.MAVLINK_MSG_ID_DISTANCE_SENSOR] = rate
    if config.autopilot.ekf_flags:
        rates[mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT] = config.autopilot.ekf_rate_hz
    return rates


def input_spin(config: ServiceConfig) -> float:
    """How long [s] the loop polls for input before it sleeps: control.lockstep_spin_us in
    lockstep (the SITL waits for our turn, we for its), never on a vehicle's timer, never on
    one CPU (spin_wait)."""
    if config.control.trigger != "lockstep":
        return 0.0
    return usable_spin(config.control.lockstep_spin_us * 1e-6)


def freeze_start_up_objects() -> None:
    """Collect the start-up garbage, then exempt what is left from the cyclic collector.

    Everything alive when the loop starts (the imported modules, pymavlink's tables, Zenoh,
    the latency histogram's bins) lives until the process ends; without gc.freeze() every
    generation-1 and -2 collection traverses it again: 1 to 4 ms, and 15 ms for a full one,
    measured inside the service's 10 ms period. Frozen, a collection looks only at what the
    run allocated since. The freeze is process-wide: where several services share a process
    (tests, the demo's rig), the first to stop unfreezes everything and the others go on
    with the full collector (slower, never wrong).
    """
    gc.collect()
    gc.freeze()


class ControlService:
    """One vehicle's controller service; `run()` returns the process exit code."""

    def __init__(
        self,
        config: ServiceConfig,
        clock: ServiceClock | None = None,
        notifier: SdNotifier | None = None,
        zenoh_config: Any = None,
    ) -> None:
        """clock: by default the vehicle's with control.trigger "lockstep", else the
        companion's monotonic clock; zenoh_config (a zenoh.Config) overrides
        config.telemetry.zenoh_config."""
        self.config = config
        self.zenoh_config = zenoh_config or config.telemetry.zenoh_config
        self.lockstep = config.control.trigger == "lockstep"
        self.clock: ServiceClock = clock or (VehicleClock() if self.lockstep else MonotonicClock())
        self.notifier = notifier or SdNotifier()
        self.stop_event = threading.Event()
        self.started = threading.Event()
        """Set once the link is open and telemetry has started (or failed to): the loop runs."""
        self.latency = LatencyHistogram()
        """Poll-to-throttle latency of the steps that sent a throttle."""
        self.acc = AdaptiveCruise(
            config.controller, config.cruise, config.spacing, config.actuator.u_max, config.control.slew_rate
        )
        self.vehicle = VehicleState(
            config.estimator,
            config.mavlink.vehicle_system,
            config.mavlink.vehicle_component,
            config.lead.source == "range",
            config.failsafe.state_timeout,
            config.failsafe.ego_gate,
            config.failsafe.lead_gate,
            config.spacing.standstill,
            autopilot=config.autopilot,
            alignment=config.alignment,
            accel_check=config.accel_check if config.accel_check.enabled else None,
        )
        self._rate_watch = RateWatch(config.autopilot, config.control.period)
        self._imu = IMU_MESSAGES[0]
        """The IMU message asked for: the preferred one until the vehicle refuses its rate."""
        self._instance: InstanceLock | None = None
        self._checkpoint_lock: InstanceLock | None = None
        self.state = State.WAITING
        self.counters: Counter[str] = Counter()
        self.lead_loss = LeadLoss(config.failsafe)
        self.recovery = RecoveryHold(config.failsafe.recovery_steps)
        self.delivery = DeliveryWatch(config.failsafe.delivery_timeout)
        self.hold_requests = HoldRequests(config.failsafe.action == "hold")
        self.schedule = StepSchedule(config.control.period, config.control.trigger, self.lockstep)
        self._ready_sent = False
        self._link: VehicleLink | None = None
        self._telemetry: Telemetry | None = None
        self._fingerprint = config.learning_fingerprint()
        self._status: dict[str, Any] = {"state": self.state.value}
        self._params: dict[str, Any] = {}
        self.checkpoints = Checkpointer(
            config.checkpoint.path, self._fingerprint, self.acc.controllers, self.counters
        )
        if config.checkpoint.warm_start:
            self.checkpoints.warm_start()

    @property
    def speed_limit(self) -> float:
        """The cruise regime's speed limit [m/s] the lead-loss policy sets (inf: none)."""
        return self.lead_loss.speed_limit

    def learned_states(self) -> dict[str, Any]:
        """Both regimes' learned state as plain data."""
        return self.checkpoints.states()

    # ---- lifecycle -------------------------------------------------------------------

    def stop(self) -> None:
        """Ask the loop to end (safe from a signal handler or another thread)."""
        self.stop_event.set()

    def run(self) -> int:
        """Open the link and telemetry, run until stopped, then stop safely. Exit code."""
        cfg = self.config
        lock_dir = lock_directory(cfg.instance.lock_dir, cfg.checkpoint.path)
        try:
            if lock_dir is not None:
                self._instance = InstanceLock.for_vehicle(
                    lock_dir, cfg.telemetry.vehicle_id, cfg.mavlink.endpoint
                )
            self._link = VehicleLink.open(
                cfg.mavlink, clock=self.clock, limits=cfg.limits, reads=self.vehicle.reads
            )
            bound = self._link.local_address
            listening = cfg.mavlink.parsed_endpoint.kind in ("udpin", "tcpin")
            endpoint = cfg.mavlink.endpoint
            if bound and listening:  # port 0: the OS's pick
                endpoint = f"{cfg.mavlink.parsed_endpoint.kind}:{bound[0]}:{bound[1]}"
            if self._instance is not None:
                self._instance.record(endpoint)
            checkpoint = cfg.checkpoint.path
            if checkpoint is not None and Path(checkpoint).parent.is_dir():  # one writer per file
                self._checkpoint_lock = InstanceLock.for_checkpoint(checkpoint, endpoint)
        except (InstanceError, LinkError) as exc:
            holder = None
            if isinstance(exc, LinkError) and "already bound" in str(exc):
                holder = (holder_of(lock_dir, cfg.mavlink.endpoint) if lock_dir else None) or port_holder(
                    cfg.mavlink.parsed_endpoint.number
                )
            log.error("cannot start: %s%s", exc, f" (held by {holder})" if holder else "")
            if self._link is not None:
                self._link.close()
                self._link = None
            self._release_locks()
            return 1
        if cfg.telemetry.enabled:
            self._start_telemetry()
        freeze_start_up_objects()
        self.started.set()
        bound = self._link.local_address
        for warning in cfg.warnings():
            log.warning(warning)
        log.info(
            "smlc-rover %s: link %s%s, waiting for vehicle %d",
            __version__,
            cfg.mavlink.endpoint,
            f" (bound {bound[0]}:{bound[1]})" if bound else "",
            cfg.mavlink.vehicle_system,
        )
        code = 0
        try:
            self._loop()
        except Exception:  # a bug must still end in throttle 0 and a restart by systemd
            log.exception("control loop failed")
            code = 1
        finally:
            try:
                self._shutdown()
            finally:  # what the run left is garbage to collect again (tests run many services)
                gc.unfreeze()
        return code

    @property
    def link(self) -> VehicleLink | None:
        """The MAVLink link while the service runs."""
        return self._link

    @property
    def telemetry(self) -> Telemetry | None:
        """The Zenoh publisher, if telemetry started."""
        return self._telemetry

    def _start_telemetry(self) -> None:
        """Telemetry if Zenoh starts; otherwise a warning, and control goes on without it."""
        t = self.config.telemetry
        try:
            history = PublisherHistory(t.sample_cache, t.event_cache, t.heartbeat_s)
            self._telemetry = Telemetry(
                t.prefix,
                t.vehicle_id,
                zenoh_config=self.zenoh_config,
                status=lambda: self._status,
                params=lambda: self._params,
                history=history,
                max_queries_per_s=t.max_queries_per_s,
                poll_interval=t.publish_interval_s,
            )
            started = self._telemetry.start()
        except Exception as exc:  # Telemetry.start never raises; this guards the constructor
            log.warning("telemetry unavailable (%s): controlling without it", exc)
            self._telemetry = None
            return
        if not started:
            log.warning("telemetry unavailable (%s): controlling without it", self._telemetry.error)

    def _release_locks(self) -> None:
        """Free the vehicle's and the checkpoint's locks (if taken)."""
        for lock in (self._instance, self._checkpoint_lock):
            if lock is not None:
                lock.release()

    def _shutdown(self) -> None:
        """Throttle 0 and release if we were driving, save, tell systemd, close everything."""
        self.notifier.stopping("stopping")
        link = self._link
        if link is not None and self.state in SENDING_STATES:
            link.send_throttle(0.0)
            link.release_throttle()
        self.checkpoints.save()
        if self._telemetry is not None:
            self._event("info", "service stopping")  # a log event: the state does not change
            self._telemetry.close()
        if link is not None:
            link.close()
        self._release_locks()
        self.notifier.close()
        summary = {**self.latency.summary(), "missed_periods": self.counters["missed_periods"]}
        log.info(
            "stopped; step latency %s",  # valid JSON: NaN (no step) as null
            json.dumps(
                {k: None if isinstance(v, float) and math.isnan(v) else v for k, v in summary.items()}
            ),
        )

    # ---- the loop --------------------------------------------------------------------

    def _loop(self) -> None:
        """Until stopped: wait for input or the next deadline, take in what arrived, then do
        whatever is due: the control step, our heartbeat, a checkpoint, the watchdog."""
        cfg, link = self.config, self._link
        assert link is not None
        schedule = self.schedule
        schedule.start(self.clock())
        heartbeat = Periodic(self.clock(), 1.0)
        checkpoint = Periodic(self.clock() + cfg.checkpoint.period_s, cfg.checkpoint.period_s)
        spin = input_spin(cfg)
        while not self.stop_event.is_set():
            link.wait_readable(schedule.wait(self.clock()), spin)
            events = link.poll()
            received_perf = time.perf_counter()
            now = self._take_in(events)
            self._watch_rates(now)
            # A position arrived: a new one, or one refused (NaN: the step fails safe), whose
            # period a lockstep SITL still waits to see acknowledged.
            position = self.vehicle.new_ego_position or self._refused_position(events)
            missed = schedule.due(now, position)
            if missed:
                self.counters["missed_periods"] += missed
            sample: Publication | None = None
            if missed is not None and self.lockstep and position:
                with link.one_datagram():  # the throttle and the acknowledgement together
                    sample = self._step(received_perf, now)
                    link.send_lockstep_ack(round(now * 1000))  # done: the SITL may go on
            elif missed is not None:
                sample = self._step(received_perf, now)
            if sample is not None:  # after the acknowledgement: the SITL's turn meanwhile
                self._publish(*sample)
            if heartbeat.due(now):
                link.send_heartbeat()
            if checkpoint.due(now):  # written by another thread: a slow disk never holds the loop
                self.checkpoints.save_in_background()
            # A throttle late within the last watchdog interval starves the watchdog.
            if self.delivery.feeds_watchdog(now, self.notifier.interval or 0.0):
                self.notifier.watchdog_if_due(now)

    def _take_in(self, events: list[Any]) -> float:
        """Feed what the link decoded to the vehicle state (ego samples first set the clock);
        the time it was taken in."""
        for event in events:
            if isinstance(event, EgoSample):
                self.clock.observe(event.time)
        received_at = self.clock()
        for event in events:
            if isinstance(event, IntervalResult):
                self._interval_result(event)
            else:
                self.vehicle.ingest(event, received_at)
        return self.clock()

    def _refused_position(self, events: list[Any]) -> bool:
        """Whether `events` hold the vehicle's LOCAL_POSITION_NED refused as invalid."""
        vehicle = self.config.mavlink.vehicle_system
        return any(
            isinstance(e, Invalid) and e.message == "LOCAL_POSITION_NED" and e.system_id == vehicle
            for e in events
        )

    def _watch_rates(self, now: float) -> None:
        """Ask for the message rates again when the position stream went quiet."""
        if self.vehicle.new_ego_position:
            self._rate_watch.position(now)
        elif not self.lockstep and self._rate_watch.due(now):
            self.counters["rates_rerequested"] += 1  # in the status, not an event:
            log.info(
                "vehicle position stream went quiet (another ground station may "
                "have changed its rates): requesting them again"
            )  # jitter repeats it
            self._request_rates(now)

    def _request_rates(self, now: float) -> None:
        """Ask the vehicle for every rate the service needs (autopilot_health.RateWatch)."""
        assert self._link is not None
        self._link.request_intervals(requested_rates(self.config, self._imu))
        self._rate_watch.requested(now)

    def _interval_result(self, result: IntervalResult) -> None:
        """Log how the vehicle answered a rate request; a refused IMU message gives way to
        the next one of IMU_MESSAGES."""
        if result.accepted:
            self.counters["intervals_accepted"] += 1
            return
        self.counters["intervals_refused"] += 1
        log.info(
            "vehicle refused or ignored the rate of message %d (result %s)",
            result.message_id,
            result.result,
        )
        if result.message_id == self._imu and self._imu != IMU_MESSAGES[-1]:
            self._imu = IMU_MESSAGES[IMU_MESSAGES.index(self._imu) + 1]
            assert self._link is not None
            self._link.request_intervals({self._imu: self.config.control.rate_hz})

    def _step(self, received_perf: float, now: float) -> Publication | None:
        """One control step: estimate, decide the state, act; what to publish of it (None for
        an ACTIVE step without new state, which has no sample).

        received_perf: time.perf_counter() when the step's input was read (for the latency).
        """
        new_position = self.vehicle.new_ego_position
        try:
            snap = self.vehicle.snapshot(now)
        except (ValueError, ArithmeticError) as exc:  # the estimator refused the data
            self.vehicle.forget_ego()
            self.counters["estimator_errors"] += 1
            log.error("estimator error: %s", exc)
            snap = self.vehicle.snapshot(now)
        if self.vehicle.events:
            self._vehicle_events()
        decision = self._throttle_delivery(
            self.recovery.hold(
                self.state,
                decide(snap, self.config.failsafe, self.config.control.enabled, self.config.limits),
            ),
            now,
        )
        if decision.reason.startswith("implausible") or (
            decision.state is State.FAILSAFE and self.state is not State.FAILSAFE
        ):
            self.vehicle.forget_all()  # ACTIVE resumes only on estimates from fresh data
        previous = self.state
        self._transition(decision)
        link = self._link
        assert link is not None
        acc_step: AccStep | None = None
        throttle: float | None = None
        if self.state is State.ACTIVE:
            if previous is not State.ACTIVE:
                self.acc.reset_command(0.0)
                self.schedule.restart()
            dt = self.schedule.dt(snap.time, new_position)
            if dt is not None:
                assert snap.ego is not None  # ACTIVE: decide() saw a fresh ego estimate
                try:
                    acc_step = self.acc.step(snap.ego, self._lead(snap), dt, self.speed_limit)
                except (ValueError, ArithmeticError) as exc:  # e.g. non-finite errors
                    self._transition(Decision(State.FAILSAFE, f"controller error: {exc}"))
                    self.counters["controller_errors"] += 1
                    self.acc.reset_command(0.0)
                    acc_step = None
                throttle = acc_step.throttle if acc_step is not None else 0.0
                link.send_throttle(throttle)
                self.counters["steps"] += 1
        elif self.state is State.FAILSAFE:
            throttle = 0.0
            self.acc.reset_command(0.0)
            link.send_throttle(0.0)
        elif previous in SENDING_STATES:
            link.send_throttle(0.0)
            link.release_throttle()
        latency_us = (time.perf_counter() - received_perf) * 1e6
        self._ask_for_hold(snap, now)
        if throttle is not None:  # a step that sent a throttle: what the latency is about
            self.latency.add(latency_us)
        if acc_step is None and self.state is State.ACTIVE:
            return None
        return (snap, acc_step, throttle, latency_us)

    def _ask_for_hold(self, snap: Snapshot, now: float) -> None:
        """With failsafe.action "hold", ask the autopilot for HOLD, which brakes to a stop
        (throttle 0 alone coasts); the vehicle leaves MANUAL, and the service with it."""
        in_manual = snap.status is not None and snap.status.mode == RoverMode.MANUAL
        if not self.hold_requests.due(self.state is State.FAILSAFE, in_manual, now):
            return
        assert self._link is not None
        self._link.request_mode(RoverMode.HOLD)
        self.counters["hold_requested"] += 1
        self._event("warning", "failsafe: asked the autopilot for HOLD (failsafe.action)")

    def _vehicle_events(self) -> None:
        """Log, count and publish what the vehicle state noticed (an accelerometer distrusted)."""
        for level, message, counter in self.vehicle.take_events():
            if counter is not None:
                self.counters[counter] += 1
            self._event(level, message)

    def _throttle_delivery(self, decision: Decision, now: float) -> Decision:
        """FAILSAFE while the throttle has not gone out for failsafe.delivery_timeout."""
        link = self._link
        sending = self.state in SENDING_STATES and decision.state in SENDING_STATES
        overdue = self.delivery.overdue(sending, link.throttle_sent_at if link else None, now)
        if overdue is None:
            return decision
        self.counters["throttle_late"] += 1
        return overdue

    def _lead(self, snap: Snapshot) -> Kinematics | None:
        """The lead the lead-loss policy lets through; its estimate is forgotten on losing it."""
        update = self.lead_loss.update(snap)
        if update.lost:
            self.vehicle.forget_lead()
        if update.event is not None:
            self._event(*update.event)
        return update.lead

    # ---- telemetry -------------------------------------------------------------------

    def _transition(self, decision: Decision) -> None:
        """Enter decision.state, logging and publishing the change."""
        if decision.state is self.state:
            return
        previous, self.state = self.state, decision.state
        level = logging.WARNING if decision.state is State.FAILSAFE else logging.INFO
        log.log(level, "%s -> %s: %s", previous.value, decision.state.value, decision.reason)
        self.counters[f"entered_{decision.state.value.lower()}"] += 1
        self.notifier.status(f"{decision.state.value}: {decision.reason}")
        if previous is State.WAITING and decision.state is not State.WAITING:
            if not self._ready_sent:
                self._ready_sent = True
                self.notifier.ready("vehicle link up")
            if self._link is not None:  # again after every reconnect: rates are not stored
                self._request_rates(self.clock())
        if self._telemetry is not None:
            self._telemetry.publish_event(
                {
                    "kind": "transition",
                    "from_state": previous.value,
                    "to_state": decision.state.value,
                    "reason": decision.reason,
                    "time": self.vehicle.ego.last_time,
                    "wall_time": time.time(),
                }
            )

    def _event(self, level: str, message: str) -> None:
        """A log line, also published as a telemetry event."""
        log.log(logging.WARNING if level == "warning" else logging.INFO, message)
        if self._telemetry is not None:
            self._telemetry.publish_event(
                {
                    "kind": "log",
                    "level": level,
                    "message": message,
                    "time": self.vehicle.ego.last_time,
                    "wall_time": time.time(),
                }
            )

    def _publish(
        self, snap: Snapshot, acc_step: AccStep | None, throttle: float | None, latency_us: float
    ) -> None:
        """Refresh the status/params answers and publish this step's sample (decimated); both
        only with telemetry, the only one to ask for the answers."""
        self.counters["samples"] += 1
        if self._telemetry is None:
            return
        n = self.counters["samples"]
        if n % SNAPSHOT_REFRESH_STEPS == 1 or self.state is not State.ACTIVE:
            self._status = self._status_body()
            self._params = self.learned_states()
        if snap.time is None or n % self.config.telemetry.decimation:
            return
        self._telemetry.publish_sample(
            sample_fields(snap, acc_step, throttle, self.state, self.acc.regime, latency_us)
        )

    def _status_body(self) -> dict[str, Any]:
        """What the status queryable answers: state, counters, version, config summary."""
        link_counters = self._link.counters if self._link is not None else None
        cfg = self.config
        return {
            "state": self.state.value,
            "regime": self.acc.regime,
            "version": __version__,
            "counters": dict(self.counters),
            "link": {
                "received": sum(link_counters.received.values()),
                "foreign": link_counters.foreign_total,
                "bad_data": link_counters.bad_data,
                "signing_rejected": link_counters.signing_rejected,
                "strangers": link_counters.strangers,
                "invalid_samples": link_counters.invalid_samples,
            }
            if link_counters
            else {},
            "config": {
                "endpoint": cfg.mavlink.endpoint,
                "controller": cfg.controller.kind,
                "rate_hz": cfg.control.rate_hz,
                "trigger": cfg.control.trigger,
                "headway": cfg.spacing.headway,
                "standstill": cfg.spacing.standstill,
                "set_speed": cfg.cruise.set_speed,
                "lead_source": cfg.lead.source,
                "fingerprint": self._fingerprint,
            },
        }


def sample_fields(
    snap: Snapshot,
    acc_step: AccStep | None,
    throttle: float | None,
    state: State,
    regime: str,
    latency_us: float,
) -> dict[str, Any]:
    """One telemetry sample (schema v1) from a control step; None marks what is unknown."""
    ego, lead = snap.ego, snap.lead
    out = acc_step.output if acc_step is not None else None
    errors = acc_step.errors if acc_step is not None else (None, None, None)
    return {
        "time": snap.time,
        "state": state.value,
        "regime": regime,
        "lead_position": lead.position if lead else None,
        "lead_speed": lead.speed if lead else None,
        "lead_accel": lead.accel if lead else None,
        "ego_position": ego.position if ego else None,
        "ego_speed": ego.speed if ego else None,
        "ego_accel": ego.accel if ego else None,
        "gap": lead.position - ego.position if lead and ego else None,
        "e": errors[0],
        "e_dot": errors[1],
        "e_ddot": errors[2],
        "s": out.s if out else None,
        "u": out.u if out else None,
        "u_c": out.u_c if out else None,
        "u_n": out.u_n if out else None,
        "throttle": throttle,
        "saturated": out.saturated if out else None,
        "k": out.k if out else None,
        "alpha": out.alpha if out else None,
        "q": out.q if out else None,
        "step_latency_us": latency_us,
    }
