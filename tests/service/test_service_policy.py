"""The control loop's small pieces alone: the step schedule and chores, the recovery hold,
the throttle delivery watch and the lead-loss policy (no link, no clock)."""

import math

import pytest

from smlc_rover.core.types import Kinematics
from smlc_rover.service.config import FailsafeConfig
from smlc_rover.service.policy import DeliveryWatch, HoldRequests, LeadLoss, RecoveryHold
from smlc_rover.service.schedule import Periodic, StepSchedule
from smlc_rover.service.states import Decision, State
from smlc_rover.service.vehicle_state import Snapshot

ACTIVE = Decision(State.ACTIVE, "state fresh and valid")


def test_periodic_chore_is_due_once_per_period():
    chore = Periodic(1.0, 0.5)
    assert [chore.due(t) for t in (0.9, 1.0, 1.2, 1.5, 1.6)] == [False, True, False, True, False]


def test_timer_schedule_counts_missed_periods_and_starts_anew():
    schedule = StepSchedule(0.1, "timer", lockstep=False)
    schedule.start(0.0)
    assert schedule.due(0.0, new_position=False) == 0
    assert schedule.due(0.05, new_position=True) is None
    assert schedule.due(0.1, new_position=False) == 0
    assert schedule.due(0.55, new_position=False) == 3  # 0.35 s late: 3 whole periods missed
    assert schedule.wait(0.55) == pytest.approx(0.1)
    assert schedule.due(0.6, new_position=False) is None
    assert schedule.dt(None, new_position=False) == 0.1


def test_position_schedule_steps_on_new_positions_with_a_grace():
    schedule = StepSchedule(0.1, "lockstep", lockstep=True)
    schedule.start(0.0)
    assert schedule.due(0.0, new_position=True) == 0
    assert schedule.due(0.15, new_position=False) is None  # lockstep: two periods' grace
    assert schedule.due(0.2, new_position=False) == 0
    assert schedule.dt(1.0, new_position=True) == 0.1  # the first after a restart: one period
    assert schedule.dt(1.02, new_position=True) == 1.02 - 1.0
    assert schedule.dt(1.02, new_position=False) is None
    assert schedule.dt(0.5, new_position=True) is None  # vehicle time went backwards
    schedule.restart()
    assert schedule.dt(7.0, new_position=True) == 0.1


def test_recovery_hold_needs_good_steps_in_a_row():
    hold = RecoveryHold(3)
    held = [hold.hold(State.FAILSAFE, ACTIVE).state for _ in range(3)]
    assert held == [State.FAILSAFE, State.FAILSAFE, State.ACTIVE]
    hold.hold(State.FAILSAFE, Decision(State.FAILSAFE, "stale"))  # a bad step starts again
    assert hold.hold(State.FAILSAFE, ACTIVE).reason == "recovering"


def test_a_failsafe_owes_its_recovery_through_waiting_and_standby():
    hold = RecoveryHold(3)
    assert hold.hold(State.ACTIVE, ACTIVE).state is State.ACTIVE  # nothing owed: no hold
    hold.hold(State.ACTIVE, Decision(State.FAILSAFE, "stale"))
    hold.hold(State.FAILSAFE, Decision(State.WAITING, "no heartbeat"))  # the link is lost
    held = [hold.hold(state, ACTIVE).state for state in (State.WAITING, State.FAILSAFE, State.FAILSAFE)]
    assert held == [State.FAILSAFE, State.FAILSAFE, State.ACTIVE]
    assert hold.hold(State.ACTIVE, ACTIVE).state is State.ACTIVE  # paid: ACTIVE stays ACTIVE
    hold.hold(State.FAILSAFE, Decision(State.STANDBY, "disarmed"))
    assert hold.hold(State.STANDBY, ACTIVE).reason == "recovering"  # re-armed: owed again


def test_delivery_watch_fails_and_starves_the_watchdog():
    watch = DeliveryWatch(0.5)
    assert watch.overdue(True, 1.0, 1.4) is None
    assert watch.overdue(False, 1.0, 9.0) is None
    late = watch.overdue(True, 1.0, 1.75)
    assert late == Decision(
        State.FAILSAFE, "throttle not delivered for 0.75 s (failsafe.delivery_timeout 0.5 s)"
    )
    assert not watch.feeds_watchdog(2.0, 1.0)
    assert watch.feeds_watchdog(2.75, 1.0)


def snapshot(time: float, lead: Kinematics | None, lead_age: float = 0.0) -> Snapshot:
    return Snapshot(
        time=time,
        ego=Kinematics(10.0, 2.0, 0.0),
        lead=lead,
        lead_age=lead_age,
        ego_age=0.0,
        status=None,
        status_age=0.0,
        heard_for=1.0,
        invalid=None,
        time_backwards=False,
        estimate_problem=None,
    )


def test_lead_loss_cruises_at_the_speed_of_the_moment_then_stops():
    policy = LeadLoss(FailsafeConfig(lead_timeout=0.5, blind_cruise=5.0))
    lead = Kinematics(20.0, 2.0, 0.0)
    assert policy.update(snapshot(0.0, lead)).event == ("info", "lead acquired")
    lost = policy.update(snapshot(1.0, lead, lead_age=0.6))
    assert (lost.lead, lost.lost, policy.speed_limit) == (None, True, 2.0)
    assert policy.update(snapshot(5.9, None)).event is None
    stop = policy.update(snapshot(6.1, None))
    assert stop.event == ("warning", "lead lost for 5 s: stopping") and policy.speed_limit == 0.0
    assert policy.update(snapshot(7.0, lead)).lead == lead and math.isinf(policy.speed_limit)


def test_hold_requests_ask_as_failsafe_starts_then_every_resend_while_in_manual():
    hold = HoldRequests(enabled=True, resend=1.0)
    assert hold.due(failsafe=True, in_manual=True, now=10.0)  # at once
    assert not hold.due(True, True, 10.5)
    assert hold.due(True, True, 11.0)  # the command may have been lost: again
    assert not hold.due(True, False, 11.5)  # in HOLD (or any mode but MANUAL): done
    assert not hold.due(False, True, 12.0)  # the failsafe is over
    assert hold.due(True, True, 12.1)  # the next one asks at once
    never = HoldRequests(enabled=False)
    assert not any(never.due(True, True, t) for t in (0.0, 5.0, 10.0))
