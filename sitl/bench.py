"""Benchmark: a lockstep run of a scenario against a simple PD client, in real-time multiples.

The endpoint runs in its own process (`python -m sitl --lockstep`), the client here;
the figure is simulated seconds per wall second of the closed loop, setup excluded. The
CPU time of both sides is reported too: on a shared machine the wall time says more about
the other programs than about the rig (in lockstep the two sides take turns, so their
CPU time per period is what a core of their own would need).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

from sitl.config import ClockConfig
from sitl.lockstep_client import SPIN_US, LockstepClient, PeriodState
from smlc_rover.proc_stats import cpu_seconds
from smlc_rover.world.scenarios import get_scenario

KP, KD, U_MAX = 10.0, 10.0, 18.0
"""A PD law on the gap [N/m, N s/m] that is stable on the paper's vehicle; u_max [N]."""


def pd_throttle(state: PeriodState) -> float:
    """Throttle that closes the gap to the lead (0 when the lead is not seen)."""
    if state.lead is None:
        return 0.0
    (lx, lv), (x, v, _) = state.lead, state.ego
    return (KP * (lx - x) + KD * (lv - v)) / U_MAX


def bench_lockstep(
    scenario: str = "paper-acc",
    duration: float | None = None,
    sitl_spin_us: float = ClockConfig.lockstep_spin_us,
    client_spin_us: float = SPIN_US,
) -> dict[str, float]:
    """Run `scenario` in lockstep for its duration, each side polling its spin [us] before it
    sleeps; return the wall time and the speed-up."""
    duration = duration or get_scenario(scenario).duration
    cmd = [
        sys.executable,
        "-m",
        "sitl",
        "--lockstep",
        "--quiet",
        "--ready",
        "--scenario",
        scenario,
        "--duration",
        str(duration),
        "--mavlink",
        "udpin:127.0.0.1:0",
        "--set",
        f"clock.lockstep_spin_us={sitl_spin_us}",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    ready = proc.stdout.readline().split()  # READY udpin:127.0.0.1:PORT
    if ready[:1] != ["READY"]:
        proc.wait()
        raise RuntimeError(f"smlc-sitl did not start (exit {proc.returncode})")
    port = ready[1].rsplit(":", 1)[1]
    client = LockstepClient(f"udpout:127.0.0.1:{port}", spin_us=client_spin_us)
    try:
        client.connect()
        client.arm_manual()
        sitl_cpu, client_cpu, start = cpu_seconds(proc.pid), time.process_time(), time.perf_counter()
        states = client.run(pd_throttle, duration)
        wall = time.perf_counter() - start
        client_cpu = time.process_time() - client_cpu
        sitl_cpu = cpu_seconds(proc.pid) - sitl_cpu
    finally:
        client.close()
        proc.wait(timeout=10)
    sim, periods = states[-1].t - states[0].t, len(states)
    return {
        "scenario_duration_s": sim,
        "wall_s": wall,
        "speedup": sim / wall,
        "periods": periods,
        "us_per_period": wall / periods * 1e6,
        "client_cpu_us_per_period": client_cpu / periods * 1e6,
        "sitl_cpu_us_per_period": sitl_cpu / periods * 1e6,
        "cpu_speedup": sim / (client_cpu + sitl_cpu),
    }


def main(argv: list[str] | None = None) -> int:
    """`smlc-sitl bench-lockstep`: print the lockstep speed-up of a scenario."""
    parser = argparse.ArgumentParser(
        prog="smlc-sitl bench-lockstep",
        description="Run a scenario in lockstep against a simple PD client; print x real time.",
    )
    parser.add_argument("--scenario", default="paper-acc")
    parser.add_argument("--duration", type=float, help="simulated seconds (default: scenario's)")
    parser.add_argument(
        "--spin-us",
        type=float,
        help=f"how long each side polls before it sleeps [us] (default: SITL clock.lockstep_spin_us "
        f"{ClockConfig.lockstep_spin_us:g}, client {SPIN_US:g}; 0: sleep at once)",
    )
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args(argv)
    spins = () if args.spin_us is None else (args.spin_us, args.spin_us)
    result = bench_lockstep(args.scenario, args.duration, *spins)
    if args.json:
        print(json.dumps(result))
    else:
        print(
            f"lockstep {args.scenario}: {result['scenario_duration_s']:.1f} s simulated in "
            f"{result['wall_s']:.2f} s: {result['speedup']:.1f}x real time "
            f"({result['periods']} periods, {result['us_per_period']:.0f} us/period; CPU per period: "
            f"client {result['client_cpu_us_per_period']:.0f} us, "
            f"SITL {result['sitl_cpu_us_per_period']:.0f} us)"
        )
    return 0
