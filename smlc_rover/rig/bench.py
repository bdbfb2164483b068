"""Benchmarks that print figures: the controller step, the simulator, the lockstep SITL, the demo
and the service in real time, with the machine they ran on."""

from __future__ import annotations

import os
import platform
import resource
import time
from pathlib import Path
from typing import Any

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
    return _median_p99(samples)


def acc_step_times(scenario_name: str = "stop-and-go", repeats: int = 3) -> dict[str, float]:
    """Median and p99 [us] of `AdaptiveCruise.step` with the service's defaults (both regimes,
    learning) in a closed loop on the scenario's true states: the step the service runs
    every control period, on inputs it sees (the plant's, without noise or estimator)."""
    from smlc_rover.core.acc import AdaptiveCruise
    from smlc_rover.core.types import Kinematics
    from smlc_rover.service.config import ServiceConfig
    from smlc_rover.sim.closed_loop import make_plant
    from smlc_rover.world.scenarios import get_scenario

    service, run = ServiceConfig(), build_run_config(scenario_name, [])
    scenario, dt = get_scenario(scenario_name), service.control.period
    samples = []
    for _ in range(repeats):
        acc = AdaptiveCruise(
            service.controller,
            service.cruise,
            service.spacing,
            service.actuator.u_max,
            service.control.slew_rate,
        )
        lead, plant = scenario.make_lead(), make_plant(run, scenario)
        for i in range(int(round(run.duration / dt))):
            t = i * dt
            x, lead_state = plant.state, lead.state(t)
            ego = Kinematics(x[0], x[1], x[2])
            start = time.perf_counter_ns()
            step = acc.step(ego, Kinematics(*lead_state), dt)
            samples.append(time.perf_counter_ns() - start)
            plant.advance(step.throttle * run.vehicle.u_max, t, dt, run.disturbance, run.vehicle.substeps)
    return _median_p99(samples)


def _median_p99(samples_ns: list[int]) -> dict[str, float]:
    """Median and p99 [us] of step times [ns], and how many there were."""
    us = np.array(samples_ns) / 1000.0
    return {
        "median_us": float(np.median(us)),
        "p99_us": float(np.percentile(us, 99)),
        "steps": len(samples_ns),
    }


def simulate_speed(repeats: int = 3) -> dict[str, float]:
    """Realtime factor of `simulate` on paper-acc with SMLC (best of `repeats`), on the wall
    clock and on the process's CPU time (less sensitive to other programs on the machine)."""
    config = build_run_config("paper-acc", [])
    factors, cpu = [], []
    for _ in range(repeats):
        cpu_start = time.process_time()
        record = simulate(config)
        cpu.append(time.process_time() - cpu_start)
        factors.append(compute_metrics(record.columns, config.duration, record.wall_s)["realtime_factor"])
    return {
        "realtime_factor": max(factors),
        "cpu_realtime_factor": config.duration / min(cpu),
        "simulated_s": config.duration,
    }


def wakeup_cost(periods: int = 300, period: float = 0.01) -> dict[str, float]:
    """What this machine charges for waking up, as a 100 Hz service does (medians, us): one
    loopback `sendto` (the throttle's system call) and a fixed piece of Python work (a 200
    step float loop), each right after sleeping `period`, against the same back to back.

    On a VM whose idle vCPU the host deschedules, both cost several times more after a
    sleep: a floor under the service's step latency that no code change removes.
    """
    import socket

    def loop() -> None:
        total = 0.0
        for i in range(200):
            total += i * 0.5

    figures = {}
    with (
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sink,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sender,
    ):
        sink.bind(("127.0.0.1", 0))
        address = sink.getsockname()
        datagram = bytes(20)
        for name, work in (("sendto", lambda: sender.sendto(datagram, address)), ("python_loop", loop)):
            for label, pause in (("after_sleep", period), ("back_to_back", 0.0)):
                samples = []
                for _ in range(periods):
                    if pause:
                        time.sleep(pause)  # the idle period being measured, on purpose
                    start = time.perf_counter_ns()
                    work()
                    samples.append(time.perf_counter_ns() - start)
                    if name == "sendto":
                        sink.recv(64)  # the sink's buffer never fills (outside the timing)
                figures[f"{name}_{label}_us"] = float(np.median(samples)) / 1000.0
    return figures


def machine() -> dict[str, Any]:
    """What the figures were measured on: CPU model, cores, Python, and the load then."""
    model = (
        next(
            (
                line.split(":", 1)[1].strip()
                for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")
            ),
            platform.processor() or "unknown",
        )
        if Path("/proc/cpuinfo").exists()
        else "unknown"
    )
    return {
        "cpu": model,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "system": platform.platform(),
        "load_1min": os.getloadavg()[0],
    }


def demo_speed(duration: float = 60.0) -> dict[str, float]:
    """`smlc-rover demo --profile ideal` on paper-acc (the figure's history is the ideal
    profile's): wall time from the first step to the last."""
    from smlc_rover.rig.demo import run_demo

    before = _cpu_self_and_children()
    result = run_demo("paper-acc", duration, profile="ideal")
    cpu = _cpu_self_and_children() - before
    return {
        "wall_s": result.wall_s,
        "realtime_factor": duration / result.wall_s,
        "cpu_s": cpu,
        "samples_active": result.metrics["samples_active"],
    }


def _cpu_self_and_children() -> float:
    """CPU time [s] of this process (every thread) and of its children waited for: the demo's
    service, subscriber and SITL, its rig's setup included."""
    return sum(
        usage.ru_utime + usage.ru_stime
        for usage in map(resource.getrusage, (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    )


def run_benchmarks(service_seconds: float = 60.0) -> dict[str, dict[str, Any]]:
    """Every figure of `smlc-rover bench`, from one run on one machine, with the ratios that
    compare them; service_seconds 0 skips the real-time service runs."""
    from sitl.bench import bench_lockstep
    from smlc_rover.rig.service_bench import service_run

    results: dict[str, dict[str, Any]] = {"machine": machine(), "wakeup": wakeup_cost()}
    results.update({f"step_{kind}": controller_step_times(kind) for kind in ("smlc", "pid", "smc")})
    results["step_acc"] = acc_step_times()
    results["simulate_paper_acc"] = simulate_speed()
    results["sitl_lockstep_paper_acc"] = bench_lockstep("paper-acc")
    results["demo_paper_acc"] = demo_speed()
    ratios = {
        "demo_vs_simulate": results["demo_paper_acc"]["realtime_factor"]
        / results["simulate_paper_acc"]["realtime_factor"]
    }
    if service_seconds > 0:
        on = results["service_telemetry_on"] = service_run(service_seconds, telemetry=True)
        off = results["service_telemetry_off"] = service_run(service_seconds, telemetry=False)
        ratios["service_p50_vs_smlc_step"] = on["p50_us"] / results["step_smlc"]["median_us"]
        ratios["service_p50_telemetry_on_vs_off"] = on["p50_us"] / off["p50_us"]
    results["ratios"] = ratios
    return results
