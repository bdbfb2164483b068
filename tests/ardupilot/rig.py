"""The real ArduPilot Rover SITL in the loop: ardurover, smlc-sitl as its physics, the service.

Every piece is its own process on loopback, as a user runs them (docs/ardupilot.md):
`smlc-sitl --ardupilot-json` (physics, lead, truth on Zenoh), `ardurover` (found through
the ARDUROVER environment variable, in a temporary directory with -w, stopped by SIGKILL
of its PID), `smlc-rover run --config config/rover-ardupilot.toml`, and optionally MAVProxy
between ArduPilot and the service (the sim_vehicle.py layout). The test process is a Zenoh
peer that records the service's telemetry and the truth, each with its arrival time, and
a MAVLink ground station on ArduPilot's SERIAL0 that records the EKF's health.

ArduPilot runs at --speedup 1: the service's timeouts, its loop latency and ArduPilot's
RC override timeout are wall-clock quantities; at N times real time every one of them
would stretch N times in the vehicle's time and the test would no longer measure the
service as it runs on a rover.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import zenoh

import smlc_rover  # noqa: F401  (MAVLink 2 before pymavlink)

# isort: split
from pymavlink import mavutil

from sitl.config import HomeConfig
from sitl.json_backend import home_argument
from smlc_rover.ports import free_port
from smlc_rover.telemetry.keys import vehicle_keys
from smlc_rover.telemetry.zconfig import peer_config, peer_config_dict

ROOT = Path(__file__).resolve().parents[2]
ARDUROVER = os.environ.get("ARDUROVER")
VEHICLE_ID = "ardurover"
SPEEDUP = 1
EKF_HEALTHY = 0x1 | 0x2 | 0x8 | 0x10  # attitude, horizontal velocity, rel. and abs. position
BIN = Path(sys.executable).parent
EKF_STATUS_REPORT = mavutil.mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT
LOCAL_POSITION = mavutil.mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED

needs_ardurover = pytest.mark.skipif(
    not ARDUROVER,
    reason="ARDUROVER is not set (the path of an ArduPilot Rover SITL binary, "
    "`./waf configure --board sitl && ./waf rover`); .ci/run sets it when the firmware is there",
)


@dataclass
class Recorder:
    """What the test process heard: telemetry, events and truth with arrival wall times,
    and ArduPilot's EKF health over MAVLink (arrival wall time, flags, system_status)."""

    samples: list[tuple[float, dict[str, Any]]] = field(default_factory=list)
    events: list[dict[str, Any]] = field(default_factory=list)
    truth: list[dict[str, Any]] = field(default_factory=list)
    health: list[tuple[float, int, int]] = field(default_factory=list)
    positions: list[tuple[float, float, float, float]] = field(default_factory=list)
    """ArduPilot's own LOCAL_POSITION_NED: (arrival wall time, time_boot [s], x, vx)."""


@dataclass
class Rig:
    """A running ArduPilot-in-the-loop run and what it recorded."""

    scenario: str
    procs: dict[str, subprocess.Popen] = field(default_factory=dict)
    rec: Recorder = field(default_factory=Recorder)
    workdir: Path = Path(".")
    ended: set[str] = field(default_factory=lambda: {"sitl"})  # may exit: the test is not broken

    def truth_time(self) -> float:
        """The scenario time of the newest truth record (-1 before the scenario started)."""
        return self.rec.truth[-1]["time"] if self.rec.truth else -1.0

    def wait(self, condition, timeout: float) -> bool:
        """Poll `condition` every 50 ms until true or timeout; its last value."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if condition():
                return True
            for name, proc in self.procs.items():
                assert proc.poll() is None or name in self.ended, (
                    f"{name} exited with {proc.returncode}: {self.log(name)[-2000:]}"
                )
            time.sleep(0.05)
        return condition()

    def log(self, name: str) -> str:
        """The output of process `name` so far."""
        path = self.workdir / f"{name}.log"
        return path.read_text(errors="replace") if path.exists() else ""

    def kill(self, name: str, sig: int = signal.SIGKILL) -> None:
        """Signal one process by its PID and reap it."""
        proc = self.procs[name]
        self.ended.add(name)
        if proc.poll() is None:
            os.kill(proc.pid, sig)
            proc.wait(timeout=10)


def _spawn(rig: Rig, name: str, argv: list[str], cwd: Path | None = None) -> None:
    out = open(rig.workdir / f"{name}.log", "w")  # noqa: SIM115 (closed with the process)
    rig.procs[name] = subprocess.Popen(
        argv,
        cwd=cwd or ROOT,
        stdout=out,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        env={**os.environ, "MAVLINK20": "1"},
    )


def _subscribe(session: zenoh.Session, rec: Recorder) -> list[Any]:
    """Subscribers that append to `rec` (callbacks only append: never block Zenoh)."""
    keys = vehicle_keys("smlc", VEHICLE_ID)

    def sample(s: zenoh.Sample) -> None:
        rec.samples.append((time.time(), json.loads(s.payload.to_bytes())))

    def event(s: zenoh.Sample) -> None:
        rec.events.append(json.loads(s.payload.to_bytes()))

    def truth(s: zenoh.Sample) -> None:
        rec.truth.append(json.loads(s.payload.to_bytes()))

    return [
        session.declare_subscriber(keys.telemetry, sample),
        session.declare_subscriber(keys.event, event),
        session.declare_subscriber(vehicle_keys("smlc", VEHICLE_ID).truth, truth),
    ]


def _watch_health(port: int, rec: Recorder, stop: threading.Event, arm: bool = False) -> None:
    """A ground station on the vehicle's GCS port: EKF_STATUS_REPORT flags and heartbeat
    state; with `arm`, it also arms the vehicle as a pilot would (our SITL boots disarmed)."""
    conn = mavutil.mavlink_connection(
        f"udpin:127.0.0.1:{port}", source_system=255, source_component=190
    )  # a pilot: the GCS id
    status, flags = -1, 0
    requested = False
    try:
        while not stop.is_set():
            msg = conn.recv_match(
                type=["HEARTBEAT", "EKF_STATUS_REPORT", "LOCAL_POSITION_NED"], blocking=True, timeout=0.2
            )
            if msg is None or msg.get_srcSystem() != 1:
                continue
            if msg.get_type() == "HEARTBEAT":
                if msg.autopilot == mavutil.mavlink.MAV_AUTOPILOT_INVALID:
                    continue
                status = msg.system_status
                if arm and not msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
                    conn.mav.command_long_send(
                        1, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
                    )
                if not requested:
                    for message, interval_us in ((EKF_STATUS_REPORT, 1e5), (LOCAL_POSITION, 2e4)):
                        conn.mav.command_long_send(
                            1,
                            1,
                            mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                            0,
                            message,
                            interval_us,
                            0,
                            0,
                            0,
                            0,
                            0,
                        )
                    requested = True
            elif msg.get_type() == "LOCAL_POSITION_NED":
                rec.positions.append((time.time(), msg.time_boot_ms * 1e-3, msg.x, msg.vx))
                continue
            else:
                flags = msg.flags
            rec.health.append((time.time(), flags, status))
    finally:
        conn.close()


def _record(rig: Rig) -> tuple[str, Path]:
    """Open the test's Zenoh peer and its subscribers; (its endpoint, the service's config)."""
    listen = f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    service_zenoh = f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    zconf = rig.workdir / "zenoh-service.json5"
    zconf.write_text(json.dumps(peer_config_dict(listen=(service_zenoh,), connect=(listen,))))
    session = zenoh.open(peer_config(listen=(listen,)))
    rig.session, rig.subscribers = session, _subscribe(session, rig.rec)  # type: ignore[attr-defined]
    return listen, zconf


def _watch(rig: Rig, gcs_port: int, arm: bool) -> None:
    """The ground station of `_watch_health` in a thread, stopped by stop_rig."""
    stop = threading.Event()
    threading.Thread(target=_watch_health, args=(gcs_port, rig.rec, stop, arm), daemon=True).start()
    rig.stop_watch = stop  # type: ignore[attr-defined]


def _truth_args(listen: str) -> list[str]:
    """smlc-sitl's options that publish the truth to the test's peer."""
    return [
        "--set",
        "truth.enabled=true",
        "--set",
        f"truth.vehicle_id={VEHICLE_ID}",
        "--set",
        f'truth.connect=["{listen}"]',
    ]


def _spawn_service(rig: Rig, svc_port: int, zconf: Path, service_args: tuple[str, ...]) -> None:
    """`smlc-rover run` with the ArduPilot config on `svc_port`, telemetry to the test."""
    _spawn(
        rig,
        "service",
        [
            str(BIN / "smlc-rover"),
            "run",
            "--config",
            "config/rover-ardupilot.toml",
            "--set",
            f'mavlink.endpoint="udpin:127.0.0.1:{svc_port}"',
            "--set",
            f'telemetry.zenoh_config="{zconf}"',
            *service_args,
        ],
    )


def start_rig(
    rig: Rig,
    duration: float,
    mavproxy: bool = False,
    sitl_args: tuple[str, ...] = (),
    service_args: tuple[str, ...] = (),
) -> None:
    """Start the processes of one run; ArduPilot boots, the service drives when it may."""
    assert ARDUROVER and Path(ARDUROVER).is_file(), f"ARDUROVER={ARDUROVER!r} is not a file"
    json_port, lead_port, gcs_port, svc_port = (free_port() for _ in range(4))
    listen, zconf = _record(rig)
    _spawn(
        rig,
        "sitl",
        [
            str(BIN / "smlc-sitl"),
            "--ardupilot-json",
            "--port",
            str(json_port),
            "--scenario",
            rig.scenario,
            "--duration",
            str(duration),
            "--mavlink",
            f"udpin:127.0.0.1:{lead_port}",
            *_truth_args(listen),
            "--set",
            "ardupilot.start_timeout=0",  # EKF3 took 20-41 s here: wait for the service
            *sitl_args,
        ],
    )
    apdir = rig.workdir / "ardurover"
    apdir.mkdir()
    serial0 = gcs_port if not mavproxy else free_port()
    ports = ["--serial0", f"udpclient:127.0.0.1:{serial0}", "--serial2", f"udpclient:127.0.0.1:{lead_port}"]
    # With MAVProxy in between, SERIAL1 goes to a port nobody reads: left to its default it
    # listens on TCP 5762, which a second ardurover on the machine cannot bind.
    ports += ["--serial1", f"udpclient:127.0.0.1:{free_port() if mavproxy else svc_port}"]
    _spawn(
        rig,
        "ardurover",
        [
            ARDUROVER,
            "-w",
            "--model",
            "JSON:127.0.0.1",
            "--sim-port-out",
            str(json_port),
            "--speedup",
            str(SPEEDUP),
            "--defaults",
            str(ROOT / "config" / "ardupilot-rover.parm"),
            "--home",
            home_argument(HomeConfig()),
            *ports,
        ],
        cwd=apdir,
    )
    if mavproxy:
        mavproxy_py = shutil.which("mavproxy.py") or str(BIN / "mavproxy.py")
        _spawn(
            rig,
            "mavproxy",
            [
                mavproxy_py,
                f"--master=udpin:127.0.0.1:{serial0}",
                "--non-interactive",
                f"--out=udp:127.0.0.1:{svc_port}",
                f"--out=udp:127.0.0.1:{gcs_port}",
                "--target-system",
                "1",
            ],
            cwd=apdir,
        )
    _spawn_service(rig, svc_port, zconf, service_args)
    _watch(rig, gcs_port, arm=False)


def start_sitl_rig(
    rig: Rig, duration: float, sitl_args: tuple[str, ...] = (), service_args: tuple[str, ...] = ()
) -> None:
    """Our own SITL as the vehicle instead of ArduPilot (real time, as ArduPilot runs),
    the service with the ArduPilot config, the same recorder: for the autopilot profile."""
    gcs_port, svc_port = free_port(), free_port()
    listen, zconf = _record(rig)
    _watch(rig, gcs_port, arm=True)
    _spawn_service(rig, svc_port, zconf, service_args)
    _spawn(
        rig,
        "sitl",
        [
            str(BIN / "smlc-sitl"),
            "--scenario",
            rig.scenario,
            "--duration",
            str(duration),
            "--mavlink",
            f"udpout:127.0.0.1:{gcs_port}",
            "--mavlink",
            f"udpout:127.0.0.1:{svc_port}",
            *_truth_args(listen),
            *sitl_args,
        ],
    )


def run_to_the_end(rig: Rig, duration: float, timeout: float) -> None:
    """Wait until the truth reaches `duration` s of scenario time, then stop every process."""
    try:
        assert rig.wait(lambda: rig.truth_time() >= duration - 0.05, timeout=timeout), (
            f"scenario at {rig.truth_time()} s; service log:\n{rig.log('service')[-3000:]}"
        )
    finally:
        stop_rig(rig)


def stop_rig(rig: Rig) -> None:
    """SIGKILL ardurover (it ignores SIGTERM), SIGTERM the others, close the recorder."""
    rig.stop_watch.set()  # type: ignore[attr-defined]
    for name in ("ardurover", "mavproxy", "service", "sitl"):
        if name in rig.procs:
            rig.kill(name, signal.SIGKILL if name in ("ardurover", "mavproxy") else signal.SIGTERM)
    for sub in rig.subscribers:  # type: ignore[attr-defined]
        sub.undeclare()
    rig.session.close()  # type: ignore[attr-defined]
    (rig.workdir / "record.json").write_text(json.dumps(rig.rec.__dict__))  # for a post-mortem
