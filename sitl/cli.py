"""`smlc-sitl`: the rover and its lead as a MAVLink endpoint, or as ArduPilot SITL's JSON physics
backend (`--ardupilot-json`); `smlc-sitl bench-lockstep`."""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sitl.clock import LockstepStalled
from sitl.config import SitlConfig, load_config
from sitl.faults import NAN_SENSORS, STUCK_ACCEL
from smlc_rover.logs import add_repeat_option, configure_logging
from smlc_rover.settings import ConfigError, to_mapping
from smlc_rover.world.scenarios import SCENARIOS

if TYPE_CHECKING:
    from sitl.endpoint import Endpoint
    from sitl.json_backend import JsonBackend

EPILOG = """\
Lockstep: the endpoint holds the simulation at t=0 until it hears the GCS id, sends
the period's messages (the vehicle's LOCAL_POSITION_NED last), and steps one period
when the controller acknowledges that position: SYSTEM_TIME from the GCS id with
time_boot_ms >= the position's (send the throttle first). The wall clock never steps
the simulation: an unacknowledged batch is re-sent every clock.lockstep_resend s, and a
controller silent for --lockstep-timeout s after its first acknowledgement ends the run
with an error (exit 3). time_boot_ms is simulation time. A lockstep wait polls the links
for clock.lockstep_spin_us (200) before it sleeps, unless only one CPU is usable.

Parameters (PARAM_SET applies at once): SIM_MASS SIM_DRAG SIM_TAU SIM_UMAX
SIM_BRAKE_GAIN SIM_SUBSTEPS, disturbance SIM_DIST_OFS/AMP/FREQ/PHASE/STEP_T/STEP,
SIM_SNR_DB (inf: no noise), faults SIM_DROP_PROB SIM_LATENCY SIM_OUTAGE SIM_LEAD_DROP
SIM_NAN_SENSOR SIM_NAN_TIME, RCMAP_THROTTLE RC_OVERRIDE_TIME SYSID_MYGCS SYSID_ENFORCE,
read-only SYSID_THISMAV and STAT_* counters of ignored input.

ArduPilot JSON backend (--ardupilot-json): answers ArduPilot SITL's servo frames
(`ardurover --model JSON:127.0.0.1`, UDP --port 9002) with the plant's state, one step
of 1/frame_rate s per frame; the throttle is servo output ardupilot.throttle_channel (3,
PWM 1000..2000, 1500 = 0) and rng_1 the forward range to the lead (RNGFND1_TYPE 100).
The scenario waits at t=0 until ArduPilot's throttle leaves neutral
(ardupilot.start, ardupilot.start_timeout). The lead keeps its own MAVLink system on
--mavlink (default udpin:127.0.0.1:14560: point ardurover's --serial2 at it).
Parameter file config/ardupilot-rover.parm, service config config/rover-ardupilot.toml.

Windows are START:END in simulated seconds. Every config key can be set with
--set section.key=value (see config/sitl.toml); --set is applied after the options.
`smlc-sitl bench-lockstep --help` benchmarks lockstep against a simple client.
"""


def _window(text: str) -> list[float]:
    start, sep, end = text.partition(":")
    try:
        if sep:
            return [float(start), float(end)]
    except ValueError:
        pass
    raise argparse.ArgumentTypeError(f"{text!r} is not START:END in seconds")


def build_parser() -> argparse.ArgumentParser:
    """The run command's options."""
    p = argparse.ArgumentParser(
        prog="smlc-sitl",
        description="Emulate a rover's longitudinal dynamics and its lead vehicle as MAVLink 2 "
        "systems (vehicle sysid 1, lead sysid 2) that ground stations and the smlc-rover "
        "service connect to.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--config", type=Path, help="TOML file (defaults: config/sitl.toml's values)")
    p.add_argument(
        "--ardupilot-json",
        action="store_true",
        help="be ArduPilot SITL's JSON physics backend (ardupilot.enabled)",
    )
    p.add_argument("--port", type=int, help="with --ardupilot-json: UDP port of ArduPilot's frames (9002)")
    p.add_argument(
        "--mavlink",
        action="append",
        metavar="URL",
        help="pymavlink connection string, repeatable (udpin:HOST:PORT, "
        "udpout:HOST:PORT, tcpin:HOST:PORT, tcp:HOST:PORT, a serial device); "
        "replaces link.mavlink (default udpin:127.0.0.1:14550 and "
        "udpout:127.0.0.1:14551), or with --ardupilot-json the lead's "
        "ardupilot.lead_links (default udpin:127.0.0.1:14560)",
    )
    p.add_argument(
        "--scenario",
        choices=[n for n, s in SCENARIOS.items() if s.plant == "vehicle"],
        help="lead trajectory and ego start (default paper-acc)",
    )
    p.add_argument("--lead-csv", metavar="PATH", help="lead trajectory from a CSV (t,x[,v,a])")
    p.add_argument("--seed", type=int, help="seed of the sensor noise and link faults")
    p.add_argument("--speedup", type=float, help="run real time times X")
    p.add_argument(
        "--lockstep",
        action="store_true",
        help="step when the controller acknowledges each period (SYSTEM_TIME)",
    )
    p.add_argument(
        "--lockstep-timeout",
        type=float,
        metavar="S",
        help="fail after S wall seconds without an acknowledgement (0: never; 10)",
    )
    p.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help="stop after S simulated seconds (default: run until stopped)",
    )
    p.add_argument(
        "--signing-key", metavar="PATH", help="MAVLink 2 signing key file (32 bytes or 64 hex digits)"
    )
    p.add_argument("--gcs-sysid", type=int, help="system id allowed to command (255)")
    p.add_argument("--snr-db", type=float, help="sensor noise SNR in dB (default: none)")
    p.add_argument("--drop", type=float, metavar="P", help="frame drop probability, both ways")
    p.add_argument("--latency", type=float, metavar="S", help="added latency of sent frames")
    p.add_argument(
        "--outage", type=_window, action="append", metavar="START:END", help="link outage window, repeatable"
    )
    p.add_argument(
        "--lead-dropout",
        type=_window,
        action="append",
        metavar="START:END",
        help="lead-sensor dropout window, repeatable",
    )
    p.add_argument("--nan-sensor", choices=NAN_SENSORS, help="sensor that reads NaN in windows")
    p.add_argument(
        "--nan-window",
        type=_window,
        action="append",
        metavar="START:END",
        help="window when --nan-sensor reads NaN, repeatable",
    )
    p.add_argument(
        "--stuck-accel",
        choices=STUCK_ACCEL,
        help="the ego accelerometer reads 0 (zero) or holds its value (frozen) in windows",
    )
    p.add_argument(
        "--stuck-accel-window",
        type=_window,
        action="append",
        metavar="START:END",
        help="window when --stuck-accel applies, repeatable",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override any config key, e.g. --set vehicle.mass=12",
    )
    p.add_argument("--print-config", action="store_true", help="print the config and exit")
    p.add_argument("--quiet", action="store_true", help="log warnings only")
    add_repeat_option(p)
    p.add_argument(
        "--ready",
        action="store_true",
        help="print 'READY URL...' on stdout once the links are open, with the "
        "ports the OS chose for port 0 (for programs that start the SITL)",
    )
    return p


OPTION_KEYS = {
    "port": "ardupilot.port",
    "mavlink": "link.mavlink",
    "scenario": "scenario",
    "lead_csv": "lead_csv",
    "seed": "seed",
    "speedup": "clock.speedup",
    "lockstep_timeout": "clock.lockstep_timeout",
    "duration": "clock.duration",
    "signing_key": "link.signing_key",
    "gcs_sysid": "link.gcs_sysid",
    "snr_db": "sensor.snr_db",
    "drop": "faults.drop_probability",
    "latency": "faults.latency",
    "outage": "faults.outages",
    "lead_dropout": "faults.lead_dropouts",
    "nan_sensor": "faults.nan_sensor",
    "nan_window": "faults.nan_windows",
    "stuck_accel": "faults.stuck_accel",
    "stuck_accel_window": "faults.stuck_accel_windows",
}


def overrides_of(args: argparse.Namespace) -> list[str]:
    """The options as `key=value` overrides, followed by the --set ones."""
    given: dict[str, Any] = {k: getattr(args, a) for a, k in OPTION_KEYS.items()}
    if args.lockstep:
        given["clock.lockstep"] = True
    if args.ardupilot_json:
        given["ardupilot.enabled"] = True
        given["ardupilot.lead_links"] = given.pop("link.mavlink")
    return [f"{k}={json.dumps(v)}" for k, v in given.items() if v is not None] + args.set


def _server(config: SitlConfig) -> Endpoint | JsonBackend:
    """The MAVLink endpoint or, with ardupilot.enabled, the JSON backend; logs where it is."""
    from sitl.endpoint import Endpoint
    from sitl.json_backend import JsonBackend, home_argument

    if config.ardupilot.enabled:
        backend = JsonBackend(config)
        logging.info(
            "ArduPilot JSON backend on udp %s:%d; lead %d on %s; scenario %s. Start "
            "ardurover with --model JSON:%s --home %s",
            config.ardupilot.address,
            backend.local_port,
            config.lead.sysid,
            ", ".join(link.url for link in backend.endpoint.links) or "no link",
            config.scenario,
            config.ardupilot.address,
            home_argument(config.home),
        )
        return backend
    endpoint = Endpoint(config)
    clock = "lockstep" if config.clock.lockstep else f"real time x{config.clock.speedup:g}"
    logging.info(
        "vehicle 1 and lead %d on %s; scenario %s; %s",
        config.lead.sysid,
        ", ".join(link.url for link in endpoint.links),
        config.scenario,
        clock,
    )
    return endpoint


def print_or_closed_pipe(text: str) -> int:
    """Print `text`; a reader that closed the pipe (`| head`) is not an error (exit 0)."""
    try:
        print(text, flush=True)
    except BrokenPipeError:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no error at exit
    return 0


def run(argv: list[str]) -> int:
    """Parse the options, build the endpoint (or JSON backend) and run it until stopped or done."""
    args = build_parser().parse_args(argv)
    configure_logging(
        logging.WARNING if args.quiet else logging.INFO, "smlc-sitl: %(message)s", args.log_repeat_interval
    )
    try:
        config = load_config(args.config, overrides_of(args))
        if args.print_config:
            return print_or_closed_pipe(json.dumps(to_mapping(config), indent=2))
        server = _server(config)
    except ConfigError as exc:
        print(f"smlc-sitl: error: {exc}", file=sys.stderr)
        return 2
    signal.signal(signal.SIGTERM, lambda *_: server.stop())
    if args.ready:
        print("READY", *server.bound_urls(), flush=True)
    with server:
        try:
            server.run()
        except KeyboardInterrupt:
            pass
        except LockstepStalled as exc:
            print(f"smlc-sitl: error: {exc}", file=sys.stderr)
            return 3
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point: `smlc-sitl [options]` or `smlc-sitl bench-lockstep [options]`."""
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["bench-lockstep"]:
        from sitl.bench import main as bench_main

        return bench_main(argv[1:])
    return run(argv)


def entry() -> None:
    """The `smlc-sitl` console script: `main`, then an exit that cannot abort at finalization
    (smlc_rover/exiting.py: Zenoh's native threads, here the truth channel's)."""
    from smlc_rover.exiting import run_and_exit

    run_and_exit(main)
