"""End to end: the SITL's accelerometer reads 0 or freezes while the lead brakes to a stop.

The SITL (a process of its own, lockstep, the `autopilot` profile) and the service talk
MAVLink over UDP on loopback; the gap and speed are the SITL's truth, over Zenoh. Without
the accelerometer check the service believed the ego acceleration stayed 0, the throttle
slammed between -1 and +1, the rover passed cruise.max_speed and hit the lead
(red team, docs/hardening.md "The accelerometer check").
"""

import pytest

from smlc_rover.rig.demo import DEMO_STREAMS_OFF, demo_service_config, run_rig

SCENARIO, DURATION = "stop-and-go", 40.0
WINDOW = (16.0, 32.0)  # the lead brakes to a stop in it, and starts again
SAFE_GAP = 0.5  # m: the run without a fault keeps 0.97 m
MAX_SPEED = 2.8  # m/s: below cruise.max_speed (3); without the check 3.6


def run(stuck: str):
    config = demo_service_config(SCENARIO, "autopilot")
    sitl = ["profile.kind=autopilot", *DEMO_STREAMS_OFF]
    if stuck != "none":
        sitl += [f'faults.stuck_accel="{stuck}"', f"faults.stuck_accel_windows=[[{WINDOW[0]}, {WINDOW[1]}]]"]
    return config, run_rig(config, SCENARIO, DURATION, ["--lockstep"], sitl_set=sitl, truth_period=0.01)


@pytest.mark.parametrize("stuck", ["zero", "frozen"])
def test_a_stuck_accelerometer_is_left_out_and_the_rover_keeps_a_safe_gap(stuck):
    config, rig = run(stuck)
    assert config.accel_check.enabled
    assert rig.truth and rig.truth[-1].time >= DURATION - 0.1
    gap = min(r.gap for r in rig.truth)
    top = max(r.ego_speed for r in rig.truth)
    assert gap >= SAFE_GAP, f"true gap {gap:.2f} m"
    assert top <= MAX_SPEED, f"true speed {top:.2f} m/s"
    active = [s for s in rig.samples if s["state"] == "ACTIVE"]
    saturated = sum(1 for s in active if s["saturated"])
    assert saturated <= 0.03 * len(active), f"{saturated} of {len(active)} samples saturated"
    assert "entered_failsafe" not in rig.service_counters
    assert rig.service_counters["accel_distrusted"] >= 1
    warnings = [e for e in rig.events if e.get("kind") == "log" and "accelerometer disagrees" in e["message"]]
    assert len(warnings) == rig.service_counters["accel_distrusted"]
    assert all(e["level"] == "warning" and WINDOW[0] <= e["time"] < WINDOW[1] for e in warnings)


def test_without_a_fault_the_accelerometer_is_never_distrusted():
    _, rig = run("none")
    assert "accel_distrusted" not in rig.service_counters
    assert not [e for e in rig.events if "accelerometer" in e.get("message", "")]
    assert min(r.gap for r in rig.truth) >= SAFE_GAP
