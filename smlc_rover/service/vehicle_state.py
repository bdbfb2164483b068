"""What the service knows of its vehicle and the lead, built from decoded MAVLink samples.

Pure: samples and the companion's monotonic time are passed in. Samples that arrive
within one control period are merged per channel (the newest value of each) and fed to
the estimators once, at the newest timestamp of the sender's own clock. Freshness is
judged on the companion's clock, from when a sample carrying a *newer* position arrived
(an IMU alone, or a repeated timestamp, does not keep the state fresh).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from smlc_rover.core.estimator import EstimatorConfig, FilterConfig, KinematicFilter
from smlc_rover.core.types import Kinematics, Measurement
from smlc_rover.mavlink import (
    EgoSample,
    EstimatorReport,
    Invalid,
    LeadSample,
    RangeSample,
    VehicleStatus,
)
from smlc_rover.service.accel_check import AccelCheck, AccelCheckConfig
from smlc_rover.service.alignment import AlignmentConfig, ClockOffset, aligned
from smlc_rover.service.autopilot_health import AutopilotConfig, EkfReport, estimate_problem
from smlc_rover.service.config import JumpGate

_NAN_MEASUREMENT = (math.nan, math.nan, math.nan)
# Each sample rejected by the gate adds 1 to a track's suspicion and each accepted one
# takes this off: an isolated glitch fades, a stream of inconsistent samples fails the state.
SUSPICION_DECAY = 0.1
SUSPICION_LIMIT = 3.0

# Messages whose invalid values make the ego state unusable (they feed the estimate, or
# the heading it is projected on); others (VFR_HUD, GPS_GLOBAL_ORIGIN, ...) are only counted.
EGO_MESSAGES = frozenset({"LOCAL_POSITION_NED", "HIGHRES_IMU", "SCALED_IMU", "ATTITUDE"})


def _merge(pending: tuple[float, float, float], new: Measurement) -> tuple[float, float, float]:
    """Newest finite value of each channel (spelled out: a generator costs more than the work)."""
    position, speed, accel, isfinite = new.position, new.speed, new.accel, math.isfinite
    return (
        position if isfinite(position) else pending[0],
        speed if isfinite(speed) else pending[1],
        accel if isfinite(accel) else pending[2],
    )


class _Track:
    """One vehicle's estimator fed with merged samples on its sender's clock.

    The filter starts only from a sample with the `required` channels (index 0: position,
    1: speed): a start from acceleration alone would leave position and speed at 0.
    Time going backwards is judged per message type (a sender stamps different messages
    with clocks of different resolution, e.g. ms and us).
    """

    def __init__(
        self,
        filter_config: FilterConfig,
        required: tuple[int, ...],
        gate: JumpGate | None = None,
        offset_window: float = 2.0,
        accel_check: AccelCheckConfig | None = None,
    ) -> None:
        """gate = the position and speed jumps beyond the prediction that reject a sample;
        offset_window = how long the sender's clock offset is judged over (alignment);
        accel_check = the check that leaves a disagreeing accelerometer out of the filter
        (service.accel_check; None: the accelerometer is always trusted)."""
        self.filter = KinematicFilter(filter_config)
        self.accel_check = AccelCheck(accel_check) if accel_check is not None else None
        self.clock = ClockOffset(offset_window)
        self.required = required
        self.gate = gate
        self.suspicion = 0.0
        self.pending = _NAN_MEASUREMENT
        self.pending_time: float | None = None
        self.last_time: float | None = None
        self.fresh_at: float | None = None
        self.estimate: Kinematics | None = None
        self.went_backwards = False
        self._last_by_message: dict[str, float] = {}

    def add(self, time: float, measurement: Measurement, message: str, now: float) -> None:
        """Queue a sample; it refreshes the track only if it brings a newer position."""
        previous = self._last_by_message.get(message)
        if previous is not None and time < previous:
            self.went_backwards = True
        self._last_by_message[message] = time
        if self.last_time is not None and time <= self.last_time and not self.went_backwards:
            return  # already covered by the estimate (or a repeated timestamp)
        if not self.went_backwards and self._implausible(time, measurement):
            self.suspicion += 1.0
            return
        self.suspicion = max(0.0, self.suspicion - SUSPICION_DECAY)
        check = self.accel_check
        if check is not None:  # after the gate: a rejected speed says nothing of the accelerometer
            if math.isfinite(measurement.speed):
                check.add_speed(time, measurement.speed)
            if math.isfinite(measurement.accel):
                check.add_accel(time, measurement.accel)
        self.pending = _merge(self.pending, measurement)
        self.pending_time = time if self.pending_time is None else max(self.pending_time, time)
        if math.isfinite(measurement.position):
            self.fresh_at = now
            self.clock.add(now, time)

    def _implausible(self, time: float, m: Measurement) -> bool:
        """Whether a sample jumps further from the estimate's prediction than the gate allows."""
        if self.gate is None or self.estimate is None or self.last_time is None:
            return False
        est, dt = self.estimate, time - self.last_time
        position_jump = abs(m.position - (est.position + est.speed * dt))
        speed_jump = abs(m.speed - (est.speed + est.accel * dt))
        return position_jump > self.gate.position or speed_jump > self.gate.speed  # NaN: False

    def update(self) -> bool:
        """Feed the merged sample to the filter; True if there was a new one."""
        if self.pending_time is None:
            return False
        if self.went_backwards:  # the sender restarted: start afresh from what it sent since
            pending, pending_time = self.pending, self.pending_time
            self.reset()
            self.pending, self.pending_time = pending, pending_time
        if not self.filter.initialised and not all(math.isfinite(self.pending[i]) for i in self.required):
            return False  # keep the channels seen so far until the required ones arrive
        dt = 0.0 if self.last_time is None else self.pending_time - self.last_time
        if self.last_time is None or dt > 0:
            pending = self.pending
            if self.accel_check is not None and self.accel_check.distrusted:
                pending = (pending[0], pending[1], math.nan)  # estimated from position and speed
            self.estimate = self.filter.update(Measurement(*pending), dt)
            self.last_time = self.pending_time
        self.pending, self.pending_time = _NAN_MEASUREMENT, None
        return True

    def reset(self) -> None:
        """Forget the estimate and the clock: the next complete sample starts afresh."""
        self.filter.reset()
        self.pending, self.pending_time = _NAN_MEASUREMENT, None
        self.estimate = None
        self.last_time = None
        self.went_backwards = False
        self._last_by_message.clear()
        self.clock.reset()

    def age(self, now: float) -> float:
        """Seconds since a sample with a newer position arrived (inf if none ever did)."""
        return math.inf if self.fresh_at is None else now - self.fresh_at


class Snapshot(NamedTuple):
    """The estimates and their health at one control step (a named tuple: immutable, and
    built several times faster than a frozen dataclass, once per step before the throttle)."""

    time: float | None
    ego: Kinematics | None
    lead: Kinematics | None
    ego_age: float
    lead_age: float
    invalid: str | None
    time_backwards: bool
    status: VehicleStatus | None
    status_age: float
    estimate_problem: str | None = None
    """Why the autopilot's own estimate must not be driven on (service.autopilot_health)."""
    heard_for: float = math.inf
    """Seconds since the vehicle's first heartbeat (inf: never heard)."""


class VehicleState:
    """Ego and lead tracks, the vehicle's last heartbeat, and open sensor faults.

    A fault (an invalid ego message) holds for `state_timeout` seconds after the last invalid
    message of that type, and clears at once with a valid sample of that type.
    """

    def __init__(
        self,
        estimator: EstimatorConfig,
        vehicle_system: int,
        vehicle_component: int,
        lead_from_range: bool,
        state_timeout: float,
        ego_gate: JumpGate,
        lead_gate: JumpGate | None = None,
        standstill: float = 0.0,
        autopilot: AutopilotConfig | None = None,
        alignment: AlignmentConfig | None = None,
        accel_check: AccelCheckConfig | None = None,
    ) -> None:
        """vehicle_system, vehicle_component: the autopilot, whose heartbeat alone counts;
        ego_gate (lead_gate) = the position and speed jumps that make an ego (lead) sample
        inconsistent; a lead whose first estimate lies within `standstill` m of the ego
        makes the state invalid until it is seen beyond it; `autopilot` gates on the
        autopilot's estimate health; `alignment` predicts both estimates to the instant of
        each snapshot (service.alignment); `accel_check` leaves an ego accelerometer that
        disagrees with the speed out of the ego estimate (service.accel_check)."""
        self.alignment = alignment or AlignmentConfig()
        self.autopilot = autopilot or AutopilotConfig()
        self.ekf: EkfReport | None = None
        self.vehicle_system, self.vehicle_component = vehicle_system, vehicle_component
        self.lead_from_range = lead_from_range
        self.state_timeout = state_timeout
        self.standstill = standstill
        window = self.alignment.window
        self.ego = _Track(
            estimator.ego, required=(0, 1), gate=ego_gate, offset_window=window, accel_check=accel_check
        )
        self._accel_distrusted = False
        self.events: list[tuple[str, str, str | None]] = []
        """(level, message, counter or None) of what the state noticed since the service last
        took them (the service logs and publishes each, and counts those naming a counter)."""
        self.lead = _Track(estimator.lead, required=(0,), gate=lead_gate, offset_window=window)
        self.lead_inside: float | None = None
        """The gap [m] of a lead that appeared inside the standstill distance (None: none)."""
        self.status: VehicleStatus | None = None
        self.status_at: float | None = None
        self.first_status_at: float | None = None
        self.faults: dict[str, tuple[str, float]] = {}
        self._range: tuple[float, float | None, float] | None = None  # (time, distance, arrived)
        self.new_ego_position = False

    @property
    def reads(self) -> frozenset[type]:
        """The kinds of sample `ingest` uses, and so all the link decodes: the lead's from
        its source, the EKF's reports only when the service gates on them."""
        kinds: set[type] = {VehicleStatus, EgoSample, RangeSample if self.lead_from_range else LeadSample}
        if self.autopilot.ekf_flags:
            kinds.add(EstimatorReport)
        return frozenset(kinds)

    def ingest(self, event: object, now: float) -> None:
        """Take one decoded event from the link (the commonest kinds are tested first)."""
        if isinstance(event, EgoSample):
            if self.faults:
                self.faults.pop(event.message, None)
            last = self.ego.last_time
            self.ego.add(event.time, event.measurement, event.message, now)
            if event.message == "LOCAL_POSITION_NED" and (last is None or event.time > last):
                self.new_ego_position = True
        elif isinstance(event, VehicleStatus):
            # A camera or gimbal on the vehicle's system id must not arm or disarm us.
            if (event.system_id, event.component_id) == (self.vehicle_system, self.vehicle_component):
                self.status, self.status_at = event, now
                if self.first_status_at is None:
                    self.first_status_at = now
        elif isinstance(event, EstimatorReport):
            if event.system_id == self.vehicle_system:
                self.ekf = EkfReport(event.flags, now)
        elif isinstance(event, LeadSample) and not self.lead_from_range:
            self.lead.add(event.time, event.measurement, event.message, now)
        elif isinstance(event, RangeSample) and self.lead_from_range:
            # The nearest reading of the period: a sensor that flickers between the lead and
            # the background must not make the lead look farther than it is.
            if (
                self._range is not None
                and event.distance is not None
                and (self._range[1] is not None and self._range[1] < event.distance)
            ):
                return
            self._range = (event.time, event.distance, now)
        elif (
            isinstance(event, Invalid)
            and event.system_id == self.vehicle_system
            and event.message in EGO_MESSAGES
        ):
            self.faults[event.message] = (event.reason, now)

    def snapshot(self, now: float) -> Snapshot:
        """Update the estimators with what arrived since the last call and report their health."""
        backwards = self.ego.went_backwards
        self.ego.update()
        check = self.ego.accel_check
        if check is not None and check.distrusted is not self._accel_distrusted:
            self._accel_event(check)
        self.new_ego_position = False
        if self.lead_from_range:
            self._lead_from_range()
        had_lead = self.lead.estimate is not None
        self.lead.update()
        self._check_appearance(had_lead)
        invalid = self._open_fault(now) if self.faults else None
        if self.lead_inside is not None:
            invalid = (
                f"lead appeared {self.lead_inside:.2f} m ahead, inside the standstill "
                f"distance ({self.standstill:g} m)"
            )
        for name, track in (("ego", self.ego), ("lead", self.lead)):
            if track.suspicion >= SUSPICION_LIMIT:
                invalid = f"{name} samples inconsistent with the estimate (jumps beyond the gate)"
                self.forget_all()  # if an estimate itself is the odd one out, restart both
        return Snapshot(
            self.ego.last_time,
            self._aligned(self.ego, now, self.alignment.ego_delay),
            self._aligned(self.lead, now, self.alignment.lead_delay),
            self.ego.age(now),
            self.lead.age(now),
            invalid,
            backwards,
            self.status,
            math.inf if self.status_at is None else now - self.status_at,
            estimate_problem(self.autopilot, self.status, self.ekf, now),
            math.inf if self.first_status_at is None else now - self.first_status_at,
        )

    def _accel_event(self, check: AccelCheck) -> None:
        """A warning when the ego accelerometer becomes distrusted, a note when it is trusted again."""
        self._accel_distrusted = check.distrusted
        cfg = check.config
        if check.distrusted:
            self.events.append(
                (
                    "warning",
                    f"ego accelerometer disagrees with the speed's rate of change by "
                    f"{check.disagreement:+.2f} m/s^2 (accel_check.threshold {cfg.threshold:g}): "
                    f"left out of the estimate until it agrees for {cfg.hold:g} s",
                    "accel_distrusted",
                )
            )
        else:
            self.events.append(
                (
                    "info",
                    f"ego accelerometer agrees with the speed again (for {cfg.hold:g} s, after "
                    f"disagreeing by up to {check.peak:.2f} m/s^2): back in the estimate",
                    None,
                )
            )

    def take_events(self) -> list[tuple[str, str, str | None]]:
        """The events since the last call, oldest first."""
        events, self.events = self.events, []
        return events

    def _open_fault(self, now: float) -> str | None:
        """The reason of the first fault seen within state_timeout of `now` (None: none open)."""
        hold = self.state_timeout
        return next((reason for reason, at in self.faults.values() if now - at <= hold), None)

    def _aligned(self, track: _Track, now: float, delay: float) -> Kinematics | None:
        """The track's estimate predicted to `now` (alignment off: as it stands)."""
        cfg = self.alignment
        if not cfg.enabled:
            return track.estimate
        return aligned(track.estimate, track.last_time, track.clock.value, now, delay, cfg.max_horizon)

    def _check_appearance(self, had_lead: bool) -> None:
        """Flag a new lead inside the standstill distance; clear it once the lead is beyond."""
        ego, lead = self.ego.estimate, self.lead.estimate
        if ego is None or lead is None or self.standstill <= 0:
            self.lead_inside = None
            return
        gap = lead.position - ego.position
        if gap >= self.standstill:
            self.lead_inside = None
        elif not had_lead or self.lead_inside is not None:
            self.lead_inside = gap

    def _lead_from_range(self) -> None:
        """A forward range becomes a lead position: ego position + range (vehicle clock)."""
        if self._range is None or self.ego.estimate is None:
            return
        time, distance, arrived = self._range
        self._range = None
        if distance is not None:
            gap_position = self.ego.estimate.position + distance
            self.lead.add(time, Measurement(position=gap_position), "DISTANCE_SENSOR", arrived)

    def forget_lead(self) -> None:
        """Drop the lead estimate (it went stale): a new lead starts a fresh track."""
        self.lead.reset()

    def forget_ego(self) -> None:
        """Drop the ego estimate (it became implausible): restart from the next full sample."""
        self.ego.reset()

    def forget_all(self) -> None:
        """Drop both estimates and their suspicion: both restart from fresh data (a rejected
        sample may have fed either; the lead's gap is relative to the ego's)."""
        for track in (self.ego, self.lead):
            track.reset()
            track.suspicion = 0.0
        self.lead_inside = None
