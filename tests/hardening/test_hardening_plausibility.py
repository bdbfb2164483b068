"""Issue 12, plausibility of what moves the throttle: a spoofed heading, a spoofed close lead."""

from __future__ import annotations

import math
import time

from service_helpers import running_service, wait_for


def state(rig) -> str:
    return rig.service.state.value


def test_a_spoofed_heading_fails_safe_and_never_commands_reverse():
    with running_service() as rig:
        assert wait_for(lambda: state(rig) == "ACTIVE", 5.0)
        start = time.monotonic()
        rig.vehicle.faults.yaw = math.pi / 2  # 90 degrees for 10 periods (10 ATTITUDEs)
        assert rig.vehicle.wait_states(10)
        rig.vehicle.faults.yaw = 0.0
        assert wait_for(lambda: rig.service.counters["entered_failsafe"] >= 1, 2.0)
        assert wait_for(lambda: state(rig) == "ACTIVE", 5.0)
        assert rig.vehicle.wait_states(100)  # the issue saw full reverse for ~2 s after the return to ACTIVE
        throttles = [c.z for c in rig.vehicle.commands_since(start)]
        assert min(throttles) >= -200, min(throttles)  # never reverse (-1000 is full)
        assert rig.vehicle.plant.state[1] > 0.5  # still driving forwards


def test_a_lead_spoofed_inside_the_standstill_distance_fails_safe():
    with running_service() as rig:
        assert wait_for(lambda: state(rig) == "ACTIVE", 5.0)
        rig.vehicle.faults.no_lead = True  # the lead is lost ...
        assert wait_for(lambda: rig.service.lead_loss.present is False, 3.0)
        start = time.monotonic()
        rig.vehicle.faults.lead_offset = 0.2 - 2.5  # the scripted lead rides 2.5 m ahead
        rig.vehicle.faults.no_lead = False  # ... and reappears 0.2 m ahead of the ego
        assert wait_for(lambda: state(rig) == "FAILSAFE", 2.0)
        assert rig.vehicle.wait_states(50)  # 50 more periods of the lead 0.2 m ahead
        assert state(rig) == "FAILSAFE"
        assert max(c.z for c in rig.vehicle.commands_since(start)) <= 300  # no +0.7 throttle


def test_a_lead_that_jumps_away_fails_safe_and_restarts_the_estimates():
    with running_service() as rig:
        assert wait_for(lambda: state(rig) == "ACTIVE", 5.0)
        start = time.monotonic()
        rig.vehicle.faults.lead_offset = 10.0  # the lead "is" 10 m farther at once
        assert wait_for(lambda: state(rig) == "FAILSAFE", 2.0)
        burst = [c.z for c in rig.vehicle.commands_since(start)]
        assert max(burst) <= 400, max(burst)  # no dash towards a phantom gap
        # the jump persists (a real cut-out): the estimates restart on it and ACTIVE resumes
        assert wait_for(lambda: state(rig) == "ACTIVE", 5.0)


def test_the_speed_limit_caps_reverse_and_reverse_can_be_forbidden():
    from smlc_rover.core.acc import AdaptiveCruise, CruiseConfig
    from smlc_rover.core.controller import ControllerConfig
    from smlc_rover.core.spacing import SpacingPolicy
    from smlc_rover.core.types import Kinematics

    def throttles(allow_reverse: bool, speed: float, lead_at: float) -> list[float]:
        acc = AdaptiveCruise(
            ControllerConfig(), CruiseConfig(allow_reverse=allow_reverse), SpacingPolicy(), 18.0, 0.0
        )
        ego, lead = Kinematics(0.0, speed, 0.0), Kinematics(lead_at, 0.0, 0.0)
        return [acc.step(ego, lead, 0.01).throttle for _ in range(50)]

    # inside the standstill distance, stopped: the controller backs off if reverse is allowed
    assert min(throttles(True, 0.0, 0.5)) < 0
    assert min(throttles(False, 0.0, 0.5)) >= 0  # ... and holds still if it is not
    # past the lead (the issue's -3.45 m/s): no further reverse at max_speed (3 m/s) backwards
    assert min(throttles(True, -2.0, -8.0)) < 0
    assert min(throttles(True, -3.5, -8.0)) >= 0
