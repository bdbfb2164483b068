"""The failsafe and lead-loss policies that hold state across steps: recovery hysteresis,
throttle delivery, asking for HOLD, and the cruise limit when the lead is lost (no I/O:
the loop acts)."""

from __future__ import annotations

import math
from typing import NamedTuple

from smlc_rover.core.types import Kinematics
from smlc_rover.service.config import FailsafeConfig
from smlc_rover.service.states import Decision, State, throttle_late
from smlc_rover.service.vehicle_state import Snapshot


class RecoveryHold:
    """Leave FAILSAFE for ACTIVE only after `steps` good steps in a row (no flapping), also
    when the way back passes through WAITING or STANDBY (a link lost for longer than the
    heartbeat timeout, the pilot re-arming): a failsafe is owed its recovery until ACTIVE."""

    def __init__(self, steps: int) -> None:
        self.steps = steps
        self._good = 0
        self._owed = False

    def hold(self, state: State, decision: Decision) -> Decision:
        """The decision, or FAILSAFE "recovering" while the good steps are too few."""
        self._owed = self._owed or state is State.FAILSAFE
        if self._owed and decision.state is State.ACTIVE:
            self._good += 1
            if self._good < self.steps:
                return Decision(State.FAILSAFE, "recovering")
            self._owed = False
        self._good = 0
        return decision


class DeliveryWatch:
    """FAILSAFE while the throttle has not gone out for delivery_timeout, and the systemd
    watchdog left unfed for a watchdog interval after such a step."""

    def __init__(self, timeout: float) -> None:
        self.timeout = timeout
        self._late_at = -math.inf

    def overdue(self, sending: bool, sent_at: float | None, now: float) -> Decision | None:
        """The FAILSAFE decision when the throttle is overdue while sending; else None."""
        late = throttle_late(sending, sent_at, now, self.timeout)
        if late is None:
            return None
        self._late_at = now
        return Decision(
            State.FAILSAFE,
            f"throttle not delivered for {late:.2f} s (failsafe.delivery_timeout {self.timeout:g} s)",
        )

    def feeds_watchdog(self, now: float, interval: float) -> bool:
        """False within `interval` of an overdue step."""
        return now - self._late_at >= interval


class HoldRequests:
    """When FAILSAFE asks the autopilot for HOLD (failsafe.action "hold"): as it starts, then
    every `resend` s while the vehicle is still in MANUAL (a lost command is sent again)."""

    def __init__(self, enabled: bool, resend: float = 1.0) -> None:
        self.enabled = enabled
        self.resend = resend
        self._asked_at: float | None = None

    def due(self, failsafe: bool, in_manual: bool, now: float) -> bool:
        """Whether to ask for HOLD at `now`."""
        if not (self.enabled and failsafe and in_manual):
            self._asked_at = None  # the next failsafe asks at once
            return False
        if self._asked_at is not None and now - self._asked_at < self.resend:
            return False
        self._asked_at = now
        return True


class PolicyEvent(NamedTuple):
    """An event the policy wants logged and published: its level and message."""

    level: str
    message: str


class LeadUpdate(NamedTuple):
    """What the lead-loss policy makes of a step: the lead to control on (None: cruise),
    whether it was lost at this step (its estimate is then forgotten), and an event (a
    named tuple, as it is built at every step before the throttle goes out)."""

    lead: Kinematics | None
    lost: bool = False
    event: PolicyEvent | None = None


class LeadLoss:
    """The lead if fresh; on losing it, hold the speed of that moment as the cruise limit, and
    after failsafe.blind_cruise s without it stop (limit 0) until one is seen again."""

    def __init__(self, failsafe: FailsafeConfig) -> None:
        self.failsafe = failsafe
        self.speed_limit = math.inf
        self.present = False  # whether the last step had a fresh lead
        self._lost_at: float | None = None  # vehicle time the lead was lost

    def update(self, snap: Snapshot) -> LeadUpdate:
        """This step's lead and what changed (the speed limit is `speed_limit` after it)."""
        failsafe = self.failsafe
        fresh = snap.lead is not None and snap.lead_age <= failsafe.lead_timeout
        lead = snap.lead if fresh else None
        present, self.present = self.present, fresh
        if fresh and not present:
            self.speed_limit = math.inf
            self._lost_at = None
            return LeadUpdate(lead, event=PolicyEvent("info", "lead acquired"))
        if not fresh and present:
            self.speed_limit = max(0.0, snap.ego.speed) if snap.ego is not None else 0.0
            self._lost_at = snap.time
            return LeadUpdate(
                lead,
                lost=True,
                event=PolicyEvent("warning", f"lead lost: cruising at {self.speed_limit:.2f} m/s at most"),
            )
        if (
            not fresh
            and self._lost_at is not None
            and snap.time is not None
            and failsafe.blind_cruise > 0
            and self.speed_limit > 0
            and snap.time - self._lost_at > failsafe.blind_cruise
        ):
            self.speed_limit = 0.0
            stopping = f"lead lost for {failsafe.blind_cruise:g} s: stopping"
            return LeadUpdate(lead, event=PolicyEvent("warning", stopping))
        return LeadUpdate(lead)
