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
        rig.vehicle.faults.yaw = math.pi / 2  # 90 degrees for 0.1 s (about 10 ATTITUDEs)
        time.sleep(0.1)
        rig.vehicle.faults.yaw = 0.0
        assert wait_for(lambda: rig.service.counters["entered_failsafe"] >= 1, 2.0)
        assert wait_for(lambda: state(rig) == "ACTIVE", 5.0)
        time.sleep(1.0)  # the issue saw full reverse for ~2 s after the return to ACTIVE
        throttles = [c.z for c in rig.vehicle.commands_since(start)]
        assert min(throttles) >= -200, min(throttles)  # never reverse (-1000 is full)
        assert rig.vehicle.plant.state[1] > 0.5  # still driving forwards


def test_a_lead_spoofed_inside_the_standstill_distance_fails_safe():
    with running_service() as rig:
        assert wait_for(lambda: state(rig) == "ACTIVE", 5.0)
        rig.vehicle.faults.no_lead = True  # the lead is lost ...
        assert wait_for(lambda: rig.service._lead_present is False, 3.0)
        start = time.monotonic()
        rig.vehicle.faults.lead_offset = 0.2 - 2.5  # the scripted lead rides 2.5 m ahead
        rig.vehicle.faults.no_lead = False  # ... and reappears 0.2 m ahead of the ego
        assert wait_for(lambda: state(rig) == "FAILSAFE", 2.0)
        time.sleep(0.5)
        assert state(rig) == "FAILSAFE"
        assert max(c.z for c in rig.vehicle.commands_since(start)) <= 300  # no +0.7 throttle
