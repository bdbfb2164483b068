"""Benchmarks that print figures: controller step time and the offline simulator's speed."""

from __future__ import annotations

import time

import numpy as np

from smlc_rover.core.controller import make_controller
from smlc_rover.sim.closed_loop import simulate
from smlc_rover.sim.config import build_run_config
from smlc_rover.sim.metrics import compute_metrics


def controller_step_times(kind: str, repeats: int = 3) -> dict[str, float]:
    """Median and p99 [us] of one step of `kind`, replaying paper-acc's recorded error signals."""
    config = build_run_config("paper-acc", [f"controller.kind={kind}"])
    cols = simulate(config).columns
    signals = list(zip(cols["e"].tolist(), cols["e_dot"].tolist(), cols["e_ddot"].tolist()))
    dt = config.control_period
    samples = []
    for _ in range(repeats):
        controller = make_controller(config.controller, config.actuator.u_max)
        for errors in signals:
            start = time.perf_counter_ns()
            controller.step(errors, dt)
            samples.append(time.perf_counter_ns() - start)
    ns = np.array(samples) / 1000.0
    return {"median_us": float(np.median(ns)), "p99_us": float(np.percentile(ns, 99)),
            "steps": len(samples)}


def simulate_speed(repeats: int = 3) -> dict[str, float]:
    """Realtime factor of `simulate` on paper-acc with SMLC (best of `repeats`)."""
    config = build_run_config("paper-acc", [])
    factors = []
    for _ in range(repeats):
        record = simulate(config)
        factors.append(compute_metrics(record.columns, config.duration, record.wall_s)[
            "realtime_factor"])
    return {"realtime_factor": max(factors), "simulated_s": config.duration}


def run_benchmarks(service_seconds: float = 60.0) -> dict[str, dict[str, float]]:
    """Every figure of `smlc-rover bench`; service_seconds 0 skips the real-time service run."""
    from sitl.bench import bench_lockstep
    from smlc_rover.service.bench import service_latency

    results = {f"step_{kind}": controller_step_times(kind) for kind in ("smlc", "pid", "smc")}
    results["simulate_paper_acc"] = simulate_speed()
    results["sitl_lockstep_paper_acc"] = bench_lockstep("paper-acc")
    if service_seconds > 0:
        results["service_loop_realtime"] = service_latency(service_seconds)
    return results
