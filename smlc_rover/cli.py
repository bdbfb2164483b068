"""`smlc-rover`: the command line. Thin: parse arguments, call the library, print results."""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from smlc_rover.exiting import run_and_exit
from smlc_rover.logs import add_repeat_option, configure_logging
from smlc_rover.outputs import require_writable
from smlc_rover.settings import ConfigError, to_mapping


def _json_safe(value: Any) -> Any:
    """JSON has no NaN or infinity: write them as null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


def print_json(value: Any) -> None:
    """One JSON document on stdout."""
    print(json.dumps(_json_safe(value), indent=2))


def cmd_simulate(args: argparse.Namespace) -> int:
    """Offline closed loop: plant, lead and controller in-process."""
    from smlc_rover.sim.closed_loop import simulate
    from smlc_rover.sim.config import build_run_config
    from smlc_rover.sim.metrics import compute_metrics
    from smlc_rover.world.scenarios import csv_scenario, get_scenario

    require_writable(args.csv, "--csv")
    require_writable(args.plot, "--plot")
    scenario = csv_scenario(args.lead_csv) if args.lead_csv else get_scenario(args.scenario)
    overrides = list(args.set)
    if args.controller:
        overrides.append(f"controller.kind={args.controller}")
    if args.duration is not None:
        overrides.append(f"duration={args.duration}")
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    config = build_run_config(scenario, overrides)
    if args.print_config:
        print_json(to_mapping(config))
        return 0
    record = simulate(config, scenario)
    metrics = compute_metrics(record.columns, config.duration, record.wall_s)
    if args.csv:
        from smlc_rover.sim.record_io import write_csv

        write_csv(record.columns, args.csv)
    if args.plot:
        from smlc_rover.consumers.plots import plot_run

        plot_run(record.columns, args.plot, f"{scenario.name}: {config.controller.kind}")
    if args.json:
        print_json(metrics)
    else:
        print(f"{scenario.name} with {config.controller.kind}: {scenario.description}")
        for key in (
            "rms_error_late",
            "max_abs_error_late",
            "uc_share_late",
            "min_gap_m",
            "collided",
            "k_final",
            "alpha_final",
            "q_final",
            "realtime_factor",
        ):
            print(f"  {key:20s} {metrics[key]}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    """Speed and memory figures, with the machine they were measured on."""
    from smlc_rover.rig.bench import run_benchmarks

    results = run_benchmarks(args.service_seconds)
    if args.json:
        print_json(results)
        return 0
    for name, figures in results.items():
        line = ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in figures.items())
        print(f"{name:24s} {line}")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    """The README's table: every controller on the nominal and perturbed runs."""
    from smlc_rover.sim.compare import markdown_table, run_matrix

    rows = run_matrix()
    if args.json:
        print_json(rows)
    else:
        print(markdown_table(rows))
    return 0


def cmd_tune_pid(args: argparse.Namespace) -> int:
    """Reproduce the committed PID gains (grid search + refinement on paper-acc)."""
    from smlc_rover.sim.tune import tune_pid

    gains = tune_pid()
    if args.json:
        print_json(gains)
    else:
        print("[controller.pid]")
        for key in ("kp", "ki", "kd"):
            print(f"{key} = {gains[key]}")
        print(f"# rms_error on paper-acc: {gains['rms_error']:.5f} m")
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    """The service: run until SIGTERM or SIGINT, then stop safely."""
    import logging
    import signal

    from smlc_rover.service.config import load_service_config
    from smlc_rover.service.loop import ControlService

    overrides = list(args.set)
    if args.zenoh_config:
        overrides.append(f"telemetry.zenoh_config={json.dumps(args.zenoh_config)}")
    config = load_service_config(args.config, overrides)
    if args.print_config:
        print_json(to_mapping(config))
        return 0
    checkpoint = config.checkpoint.path
    if checkpoint is not None and not Path(checkpoint).parent.is_dir():
        raise ConfigError(f"checkpoint.path: the directory of {checkpoint} does not exist")
    repeats = configure_logging(
        args.log_level.upper(), "%(asctime)s %(levelname)s %(name)s: %(message)s", args.log_repeat_interval
    )
    service = ControlService(config)
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda *_: service.stop())
    code = service.run()
    for line in repeats.pending():  # the lines the rate limit held back, and how many
        logging.getLogger("smlc_rover.service").info(line)
    return code


def cmd_demo(args: argparse.Namespace) -> int:
    """SITL in lockstep + the service + a telemetry subscriber: the README's main job."""
    import logging

    from smlc_rover.rig.demo import RigError, run_demo

    require_writable(args.plot, "--plot")
    if args.zenoh_config is not None:
        import zenoh

        from smlc_rover.telemetry.zconfig import ZenohConfigError, load_config

        try:
            load_config(args.zenoh_config, zenoh.Config())  # read it now: fail before the rig
        except ZenohConfigError as exc:
            raise ConfigError(f"demo --zenoh-config: {exc}") from None
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise ConfigError(f"demo --duration: must be a positive number of seconds, got {args.duration:g}")
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        result = run_demo(args.scenario, args.duration, args.zenoh_config, args.profile)
    except RigError as exc:  # a piece of the rig died or never started: say which
        print(f"smlc-rover demo: {exc}", file=sys.stderr)
        return 1
    if args.plot and result.samples:
        from smlc_rover.consumers.columns import samples_to_columns
        from smlc_rover.consumers.plots import plot_run

        plot_run(
            samples_to_columns(result.samples),
            args.plot,
            f"demo {args.scenario} ({args.profile} profile): SITL + service, from telemetry",
        )
    if args.json:
        print_json(result.metrics)
        return 0 if result.samples else 1
    m = result.metrics
    print(
        f"demo {args.scenario}, {args.profile} profile: {m['samples_received']} telemetry samples over "
        f"{m['simulated_s']:.1f} s simulated in {result.wall_s:.1f} s wall "
        f"({m.get('realtime_factor', 0):.0f}x real time), telemetry on "
        f"{args.zenoh_config or result.zenoh_endpoint}"
    )
    for key, value in m.items():  # the figures of `simulate --json`, from the telemetry
        print(f"  {key:22s} {value}")
    if args.plot:
        print(f"  plot written to {args.plot}")
    return 0 if result.samples else 1


def cmd_fuzz(args: argparse.Namespace) -> int:
    """Random, mutated and replayed frames at the service and the SITL; exit 1 on a failure."""
    import logging

    from smlc_rover.rig.fuzz import run_fuzz

    configure_logging(logging.ERROR, "%(levelname)s %(name)s: %(message)s")
    if args.frames < 100:
        raise ConfigError(f"fuzz --frames: at least 100, got {args.frames}")
    summary = run_fuzz(args.frames, args.seed)
    if args.json:
        print_json(summary)
    else:
        print(
            f"fuzz: {summary['frames']} frames, {summary['crashes']} crashes, "
            f"{summary['out_of_limits']} throttle commands outside the limits: "
            f"{'OK' if summary['ok'] else 'FAILED'}"
        )
        for part in ("service", "sitl"):
            p = summary[part]
            print(
                f"  {part:8s} {p['frames']} frames {p['kinds']}, {p['crashes']} crashes, "
                f"{p['throttle_commands']} throttle checked, {p['out_of_limits']} outside; "
                f"{p['counters']}"
            )
            for note in p["notes"][:10]:
                print(f"           {note}")
    return 0 if summary["ok"] else 1


def cmd_soak(args: argparse.Namespace) -> int:
    """The rig in lockstep for hours, streaming; exit 1 naming the bound a check broke."""
    import logging

    from smlc_rover.rig.demo import RigError
    from smlc_rover.rig.soak import (
        SoakLimits,
        format_header,
        format_report,
        format_row,
        run_soak,
        soak_service_config,
    )

    hours = args.hours if args.minutes is None else args.minutes / 60.0
    interval = args.interval if args.interval is not None else min(3600.0, hours * 3600.0)
    for name, value in (
        ("--hours/--minutes", hours),
        ("--interval", interval),
        ("--memory-max", args.memory_max),
    ):
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(f"soak {name}: must be a positive number, got {value:g}")
    if not (math.isfinite(args.memory_growth) and args.memory_growth >= 0):
        raise ConfigError(f"soak --memory-growth: must be >= 0 MB, got {args.memory_growth:g}")
    soak_service_config(args.set)  # a bad --set is a message before anything starts
    logging.basicConfig(level=logging.ERROR, format="%(levelname)s %(name)s: %(message)s")
    limits = SoakLimits(args.memory_growth, args.memory_max)
    print(format_header(), file=sys.stderr, flush=True)  # a row per interval as it ends

    def progress(row: dict[str, Any]) -> None:
        print(format_row(row), file=sys.stderr, flush=True)

    try:
        report = run_soak(hours, interval, args.set, limits, on_row=progress)
    except RigError as exc:
        print(f"smlc-rover soak: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print_json(report)
    else:
        print(format_report(report))
    for failure in report["failures"]:
        print(f"smlc-rover soak: FAILED: {failure}", file=sys.stderr)
    return 0 if report["ok"] else 1


def cmd_config_write(args: argparse.Namespace) -> int:
    from smlc_rover.shipped import write_configs

    try:
        written = write_configs(Path(args.directory), force=args.force)
    except FileExistsError as exc:
        print(f"smlc-rover config write: {exc}; nothing written (--force overwrites)", file=sys.stderr)
        return 1
    for path in written:
        print(path)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    from smlc_rover.consumers.subcommands import register_consumer_commands

    parser = argparse.ArgumentParser(
        prog="smlc-rover",
        description="Sliding Mode Learning Control for lead-vehicle following on a rover.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    sim = sub.add_parser("simulate", help="offline closed loop with a plot, CSV or JSON metrics")
    source = sim.add_mutually_exclusive_group()
    source.add_argument(
        "--scenario", default="paper-acc", help="paper-acc, paper-noise, stop-and-go, lead-braking, cut-in"
    )
    source.add_argument("--lead-csv", metavar="FILE", help="lead trajectory with columns t,x[,v,a]")
    sim.add_argument("--controller", choices=("smlc", "pid", "smc"))
    sim.add_argument("--duration", type=float, metavar="S")
    sim.add_argument("--seed", type=int)
    sim.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override any parameter, e.g. vehicle.mass=18 (repeatable)",
    )
    sim.add_argument("--print-config", action="store_true", help="print the run's config and exit")
    sim.add_argument("--csv", metavar="FILE", help="write every step to a CSV file")
    sim.add_argument("--plot", metavar="FILE.png", help="write the paper's figure panels")
    sim.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    sim.set_defaults(func=cmd_simulate)

    bench = sub.add_parser(
        "bench", help="print speed figures: controller step, simulator, lockstep SITL, service loop latency"
    )
    bench.add_argument("--json", action="store_true")
    bench.add_argument(
        "--service-seconds",
        type=float,
        default=60.0,
        metavar="S",
        help="length of the real-time service latency run (0: skip; 60)",
    )
    bench.set_defaults(func=cmd_bench)

    compare = sub.add_parser("compare", help="smlc vs pid vs smc on nominal and perturbed runs")
    compare.add_argument("--json", action="store_true")
    compare.set_defaults(func=cmd_compare)

    run = sub.add_parser("run", help="the controller service (MAVLink in, throttle out, telemetry)")
    run.add_argument("--config", metavar="FILE", help="TOML config (default: built-in defaults)")
    run.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config key, e.g. cruise.set_speed=1.5 (repeatable)",
    )
    run.add_argument("--zenoh-config", metavar="FILE", help="Zenoh JSON5 config for telemetry")
    run.add_argument("--log-level", default="info", choices=("debug", "info", "warning", "error"))
    add_repeat_option(run)
    run.add_argument(
        "--print-config", action="store_true", help="print the effective configuration as JSON and exit"
    )
    run.set_defaults(func=cmd_run)

    demo = sub.add_parser("demo", help="SITL in lockstep + service + telemetry, nothing to set up")
    demo.add_argument(
        "--scenario", default="paper-acc", choices=("paper-acc", "stop-and-go", "lead-braking", "cut-in")
    )
    demo.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="simulated seconds (default: the scenario's)",
    )
    demo.add_argument(
        "--profile",
        default="autopilot",
        choices=("autopilot", "ideal"),
        help="how the SITL reports the vehicle's state: as an autopilot does (lagged, biased, "
        "noisy, as ArduPilot was measured; the default) or ideal (the paper's reproduction)",
    )
    demo.add_argument("--json", action="store_true", help="print the summary as JSON")
    demo.add_argument("--plot", metavar="FILE.png", help="the paper's panels, from telemetry")
    demo.add_argument(
        "--zenoh-config",
        metavar="FILE",
        help="Zenoh JSON5 config for the service and the demo's subscriber alike "
        "(a client of a router, e.g. config/zenoh-client.json5)",
    )
    demo.set_defaults(func=cmd_demo)

    fuzz = sub.add_parser(
        "fuzz",
        help="throw random, mutated and replayed MAVLink frames at "
        "the service and the SITL on loopback; exit 1 on a crash or a "
        "throttle outside the limits",
    )
    fuzz.add_argument("--frames", type=int, default=100_000, help="frames in all (100000)")
    fuzz.add_argument("--seed", type=int, default=0)
    fuzz.add_argument("--json", action="store_true", help="print the summary as JSON")
    fuzz.set_defaults(func=cmd_fuzz)

    soak = sub.add_parser(
        "soak",
        help="the SITL and the service in lockstep for hours "
        "(scenario soak), streaming; k, alpha, gap, memory per hour; exit 1 "
        "when k or alpha reach their caps, memory grows or a collision happens",
    )
    length = soak.add_mutually_exclusive_group()
    length.add_argument("--hours", type=float, default=24.0, help="simulated hours (24)")
    length.add_argument("--minutes", type=float, help="simulated minutes instead")
    soak.add_argument(
        "--interval",
        type=float,
        metavar="S",
        help="simulated seconds a row of the report (3600, or the run if shorter)",
    )
    soak.add_argument(
        "--memory-growth",
        type=float,
        default=8.0,
        metavar="MB",
        help="bound on either process's RSS growth, first window to last (8)",
    )
    soak.add_argument(
        "--memory-max", type=float, default=400.0, metavar="MB", help="bound on either process's RSS (400)"
    )
    soak.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a service config key, e.g. controller.smlc.k_max=10",
    )
    soak.add_argument("--json", action="store_true", help="print the report as JSON")
    soak.set_defaults(func=cmd_soak)

    config = sub.add_parser("config", help="the shipped configuration files")
    config_sub = config.add_subparsers(dest="config_command", required=True)
    write = config_sub.add_parser(
        "write",
        help="write rover.toml, sitl.toml, the Zenoh configs, the systemd unit and the "
        "ArduPilot files into DIR, to start a deployment from",
    )
    write.add_argument("directory", metavar="DIR")
    write.add_argument("--force", action="store_true", help="overwrite files that exist")
    write.set_defaults(func=cmd_config_write)

    tune = sub.add_parser("tune-pid", help="reproduce the PID baseline's committed gains")
    tune.add_argument("--json", action="store_true")
    tune.set_defaults(func=cmd_tune_pid)
    register_consumer_commands(sub)
    return parser


OPTIONAL_PACKAGES = {"matplotlib": "plot", "mcap": "record", "foxglove": "foxglove"}
"""Packages only some commands need, and the extra that installs each (pyproject)."""


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `smlc-rover` console script."""
    args = build_parser().parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except ConfigError as exc:
        print(f"smlc-rover: configuration error: {exc}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as exc:
        package = (exc.name or "").split(".")[0]
        if package not in OPTIONAL_PACKAGES:
            raise
        print(
            f"smlc-rover: this command needs {package}, which is not installed: "
            f"pip install 'smlc-rover[{OPTIONAL_PACKAGES[package]}]'",
            file=sys.stderr,
        )
        return 2
    except BrokenPipeError:  # e.g. piped into `head`
        return 0


def entry() -> None:
    """The `smlc-rover` console script: `main`, then an exit that cannot abort (exiting.py)."""
    run_and_exit(main)


if __name__ == "__main__":
    entry()
