"""Benchmark of the service loop in real time: state-received-to-throttle-sent latency at 100 Hz."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from smlc_rover.service.demo import demo_service_config, run_rig


def service_latency(seconds: float = 60.0) -> dict[str, float]:
    """p50/p99/max step latency [us] and missed periods over `seconds` of real-time SITL.

    The service steps on each LOCAL_POSITION_NED (100 Hz from the SITL in real time), with
    telemetry on and a subscriber connected; latency is from the poll that delivered the
    state to the throttle sent. A missed period is a gap of more than 1.5 periods between
    the vehicle times of consecutive steps.
    """
    demo = demo_service_config("paper-acc")
    # Real time: the companion's clock and no lockstep acknowledgements.
    config = replace(demo, control=replace(demo.control, trigger="ego_position"))
    run = run_rig(config, "paper-acc", seconds, [])
    steps = [s for s in run.samples if s["state"] == "ACTIVE" and s.get("u") is not None]
    latency = np.array([s["step_latency_us"] for s in steps])
    times = np.array([s["time"] for s in steps])
    period = config.control.period
    gaps = np.diff(times) if len(times) > 1 else np.zeros(0)
    return {
        "p50_us": float(np.percentile(latency, 50)) if len(latency) else float("nan"),
        "p99_us": float(np.percentile(latency, 99)) if len(latency) else float("nan"),
        "max_us": float(latency.max()) if len(latency) else float("nan"),
        "steps": len(steps),
        "missed_periods": int(np.sum(np.round(gaps / period) - 1, where=gaps > 1.5 * period)),
        "seconds": seconds,
    }
