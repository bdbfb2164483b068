"""What the service knows of its vehicle and the lead, built from decoded MAVLink samples.

Pure: samples and the companion's monotonic time are passed in. Samples that arrive
within one control period are merged per channel (the newest value of each) and fed to
the estimators once, at the newest timestamp of the sender's own clock. Freshness is
judged on the companion's clock, from when samples arrived.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from smlc_rover.core.estimator import EstimatorConfig, KinematicFilter
from smlc_rover.core.types import Kinematics, Measurement
from smlc_rover.mavlink import EgoSample, Invalid, LeadSample, RangeSample, VehicleStatus

_NAN_MEASUREMENT = (math.nan, math.nan, math.nan)


def _merge(pending: tuple[float, float, float], new: Measurement) -> tuple[float, float, float]:
    """Newest finite value of each channel."""
    return tuple(n if math.isfinite(n) else p  # type: ignore[return-value]
                 for p, n in zip(pending, (new.position, new.speed, new.accel)))


class _Track:
    """One vehicle's estimator fed with merged samples on its sender's clock."""

    def __init__(self, filter_config) -> None:
        self.filter = KinematicFilter(filter_config)
        self.pending = _NAN_MEASUREMENT
        self.pending_time: float | None = None
        self.last_time: float | None = None
        self.arrived_at: float | None = None
        self.estimate: Kinematics | None = None
        self.went_backwards = False

    def add(self, time: float, measurement: Measurement, now: float) -> None:
        """Queue a sample; a timestamp older than the last one used marks time as gone backwards."""
        if self.last_time is not None and time < self.last_time:
            self.went_backwards = True
        self.pending = _merge(self.pending, measurement)
        self.pending_time = time if self.pending_time is None else max(self.pending_time, time)
        self.arrived_at = now

    def update(self) -> bool:
        """Feed the merged sample to the filter; True if there was a new one."""
        if self.pending_time is None:
            return False
        if self.went_backwards:  # the sender restarted: start the estimate afresh
            self.filter.reset()
            self.last_time = None
            self.went_backwards = False
        dt = 0.0 if self.last_time is None else self.pending_time - self.last_time
        if self.last_time is None or dt > 0:
            self.estimate = self.filter.update(Measurement(*self.pending), dt)
            self.last_time = self.pending_time
        self.pending, self.pending_time = _NAN_MEASUREMENT, None
        return True

    def age(self, now: float) -> float:
        """Seconds since the last sample arrived (inf if none ever did)."""
        return math.inf if self.arrived_at is None else now - self.arrived_at


@dataclass(frozen=True)
class Snapshot:
    """The estimates and their health at one control step."""

    time: float | None
    ego: Kinematics | None
    lead: Kinematics | None
    ego_age: float
    lead_age: float
    invalid: str | None
    time_backwards: bool
    status: VehicleStatus | None
    status_age: float


class VehicleState:
    """Ego and lead tracks, the vehicle's last heartbeat, and open sensor faults."""

    def __init__(self, estimator: EstimatorConfig, vehicle_system: int, lead_from_range: bool) -> None:
        self.vehicle_system = vehicle_system
        self.lead_from_range = lead_from_range
        self.ego = _Track(estimator.ego)
        self.lead = _Track(estimator.lead)
        self.status: VehicleStatus | None = None
        self.status_at: float | None = None
        self.faults: dict[str, str] = {}
        self._range: tuple[float, float | None, float] | None = None  # (time, distance, arrived)
        self.new_ego_position = False

    def ingest(self, event: object, now: float) -> None:
        """Take one decoded event from the link."""
        if isinstance(event, VehicleStatus):
            if event.system_id == self.vehicle_system:
                self.status, self.status_at = event, now
        elif isinstance(event, EgoSample):
            self.faults.pop(event.message, None)
            was_backwards = self.ego.went_backwards
            self.ego.add(event.time, event.measurement, now)
            if event.message == "LOCAL_POSITION_NED" and not was_backwards:
                self.new_ego_position = True
        elif isinstance(event, LeadSample) and not self.lead_from_range:
            self.lead.add(event.time, event.measurement, now)
        elif isinstance(event, RangeSample) and self.lead_from_range:
            self._range = (event.time, event.distance, now)
        elif isinstance(event, Invalid) and event.system_id == self.vehicle_system:
            self.faults[event.message] = event.reason

    def snapshot(self, now: float) -> Snapshot:
        """Update the estimators with what arrived since the last call and report their health."""
        backwards = self.ego.went_backwards
        self.ego.update()
        self.new_ego_position = False
        if self.lead_from_range:
            self._lead_from_range(now)
        self.lead.update()
        invalid = next(iter(self.faults.values()), None)
        return Snapshot(
            self.ego.last_time, self.ego.estimate, self.lead.estimate, self.ego.age(now),
            self.lead.age(now), invalid, backwards, self.status,
            math.inf if self.status_at is None else now - self.status_at,
        )

    def _lead_from_range(self, now: float) -> None:
        """A forward range becomes a lead position: ego position + range (vehicle clock)."""
        if self._range is None or self.ego.estimate is None:
            return
        time, distance, arrived = self._range
        self._range = None
        if distance is not None:
            gap_position = self.ego.estimate.position + distance
            self.lead.add(time, Measurement(position=gap_position), arrived)

    def forget_lead(self) -> None:
        """Drop the lead estimate (it went stale): a new lead starts a fresh track."""
        self.lead.filter.reset()
        self.lead.estimate = None
        self.lead.last_time = None
