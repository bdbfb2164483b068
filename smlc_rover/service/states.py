"""The service's states and the rule that picks one each step (pure).

WAITING   no vehicle heartbeat: nothing is sent but our heartbeat.
STANDBY   link up, but the vehicle is not an ArduPilot rover or boat, not armed, not in
          MANUAL, or the service is disabled, or no state has arrived yet within
          state_timeout of the first heartbeat: no throttle is sent (the pilot has it).
ACTIVE    the controller drives the throttle.
FAILSAFE  armed in MANUAL but the state is stale, invalid (NaN, out of range) or its
          time went backwards: throttle 0 every period until the data are good again.
"""

from __future__ import annotations

import enum
import math
from typing import NamedTuple

from smlc_rover.core.types import StateLimits
from smlc_rover.service.config import FailsafeConfig
from smlc_rover.service.vehicle_state import Snapshot


class State(enum.StrEnum):
    """Service states (the telemetry's `state` field)."""

    WAITING = "WAITING"
    STANDBY = "STANDBY"
    ACTIVE = "ACTIVE"
    FAILSAFE = "FAILSAFE"


class Decision(NamedTuple):
    """The state for this step and why (the reason goes into the transition event); a named
    tuple, as it is built at every step before the throttle goes out."""

    state: State
    reason: str


def decide(snapshot: Snapshot, failsafe: FailsafeConfig, enabled: bool, limits: StateLimits) -> Decision:
    """The state the service must be in, given what it knows now.

    `limits` (the `[limits]` table) bound the estimate as well as the samples:
    alternating junk within the sample limits can still drive an estimate beyond them. A
    fresh lead must move within max_speed either way, with min_gap <= gap <= max_position.
    """
    status = snapshot.status
    if status is None or snapshot.status_age > failsafe.heartbeat_timeout:
        return Decision(State.WAITING, "no vehicle heartbeat")
    if not status.is_ardupilot_rover:
        return Decision(State.STANDBY, f"vehicle is {status.kind}, not ArduPilot Rover: never driven")
    if not enabled:
        return Decision(State.STANDBY, "service disabled")
    if not status.armed:
        return Decision(State.STANDBY, "vehicle disarmed")
    if not status.is_manual:
        return Decision(State.STANDBY, f"vehicle in {status.mode_name}, not MANUAL")
    if snapshot.time_backwards:
        return Decision(State.FAILSAFE, "vehicle time went backwards")
    if snapshot.invalid is not None:
        return Decision(State.FAILSAFE, f"invalid state: {snapshot.invalid}")
    if snapshot.estimate_problem is not None:
        return Decision(State.FAILSAFE, f"autopilot estimate unhealthy: {snapshot.estimate_problem}")
    ego = snapshot.ego
    if ego is None and math.isinf(snapshot.ego_age) and snapshot.heard_for <= failsafe.state_timeout:
        # The heartbeat came first (the usual order): no state yet is not a stale state.
        return Decision(State.STANDBY, "no vehicle state yet")
    if ego is None or snapshot.ego_age > failsafe.state_timeout:
        return Decision(State.FAILSAFE, f"state stale for {snapshot.ego_age:.2f} s")
    if not (
        abs(ego.speed) <= limits.max_speed
        and abs(ego.accel) <= limits.max_accel
        and abs(ego.position) <= limits.max_position
    ):
        return Decision(
            State.FAILSAFE,
            f"implausible estimate: speed {ego.speed:.3g} m/s, "
            f"accel {ego.accel:.3g} m/s^2, position {ego.position:.3g} m",
        )
    lead = snapshot.lead
    if lead is not None and snapshot.lead_age <= failsafe.lead_timeout:
        gap = lead.position - ego.position
        if not (abs(lead.speed) <= limits.max_speed and failsafe.min_gap <= gap <= limits.max_position):
            return Decision(
                State.FAILSAFE, f"implausible lead estimate: speed {lead.speed:.3g} m/s, gap {gap:.3g} m"
            )
    return Decision(State.ACTIVE, "state fresh and valid")


def throttle_late(sending: bool, sent_at: float | None, now: float, timeout: float) -> float | None:
    """Seconds since the throttle last went out, when that exceeds `timeout` while sending
    (the link cannot deliver it at the control rate); None when it is on time."""
    if not sending or sent_at is None or now - sent_at <= timeout:
        return None
    return now - sent_at
