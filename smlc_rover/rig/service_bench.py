"""Benchmark of the service in real time: a `smlc-rover run` process at 100 Hz against the
real-time SITL (stop-and-go), as on a rover: the timer trigger, the shipped defaults.

Latency (the poll that delivered the state to the throttle sent) and missed periods come
from the service's own histogram, logged when it stops; CPU use (process CPU time over
wall time, % of one core) and resident memory from /proc. Telemetry on (with a subscriber
connected) and off are two runs of the same length.
"""

from __future__ import annotations

import json
import queue
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from smlc_rover.ports import free_port
from smlc_rover.proc_stats import cpu_seconds, memory_mb
from smlc_rover.rig.demo import RigError, arm_as_pilot
from smlc_rover.telemetry.zconfig import consumer_config, peer_config_dict

VEHICLE = "bench"


class _Lines:
    """A process's stderr, line by line, in the background."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.queue: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._read, args=(proc,), daemon=True).start()

    def _read(self, proc: subprocess.Popen[str]) -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            self.queue.put(line)

    def wait(self, pattern: str, timeout: float) -> re.Match[str]:
        """The first new line matching `pattern`; RigError after `timeout`."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                line = self.queue.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                raise RigError(f"the service never logged /{pattern}/: {self.seen[-5:]}") from None
            self.seen.append(line)
            if found := re.search(pattern, line):
                return found


def _service(tmp: Path, telemetry: bool) -> tuple[subprocess.Popen[str], _Lines, int, str]:
    """`smlc-rover run` on port 0; its port and Zenoh endpoint once it is up."""
    endpoint = f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    zconfig = tmp / "zenoh.json5"
    zconfig.write_text(json.dumps(peer_config_dict(listen=(endpoint,))))
    overrides = [
        'mavlink.endpoint="udpin:127.0.0.1:0"',
        "mavlink.lead_system=2",
        "mavlink.track_heading_deg=0",
        f'telemetry.vehicle_id="{VEHICLE}"',
        f"telemetry.enabled={str(telemetry).lower()}",
        f"telemetry.zenoh_config={json.dumps(str(zconfig))}",
    ]
    proc = subprocess.Popen(
        [sys.executable, "-m", "smlc_rover.cli", "run", *(a for o in overrides for a in ("--set", o))],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    lines = _Lines(proc)
    port = int(lines.wait(r"bound 127\.0\.0\.1:(\d+)", 30).group(1))
    return proc, lines, port, endpoint


def service_run(seconds: float, telemetry: bool = True) -> dict[str, Any]:
    """One real-time run of `seconds` ACTIVE: latency, missed periods, CPU and memory."""
    from smlc_rover.telemetry.subscriber import TelemetrySubscriber

    with tempfile.TemporaryDirectory() as tmp:
        proc, lines, port, endpoint = _service(Path(tmp), telemetry)
        subscriber = TelemetrySubscriber(consumer_config((endpoint,)), vehicle=VEHICLE) if telemetry else None
        sitl = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "sitl",
                "--scenario",
                "stop-and-go",
                "--quiet",
                "--ready",
                "--duration",
                str(seconds + 30),
                "--mavlink",
                "udpin:127.0.0.1:0",
                "--mavlink",
                f"udpout:127.0.0.1:{port}",
            ],
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            assert sitl.stdout is not None
            gcs_url = sitl.stdout.readline().split()[1]
            if subscriber is not None and not subscriber.wait_alive(VEHICLE, timeout=10.0):
                raise RigError("the telemetry subscriber never saw the service")
            arm_as_pilot(gcs_url)
            lines.wait(r"-> ACTIVE", 30)
            cpu0, wall0 = cpu_seconds(proc.pid), time.monotonic()
            time.sleep(seconds)  # the benchmark's measuring window, on the wall clock
            cpu, wall = cpu_seconds(proc.pid) - cpu0, time.monotonic() - wall0
            memory = memory_mb(proc.pid)
            proc.send_signal(signal.SIGTERM)
            summary = json.loads(lines.wait(r"stopped; step latency (\{.*\})", 30).group(1))
            received = len(subscriber.samples()) if subscriber is not None else 0
        finally:
            for child in (proc, sitl):
                if child.poll() is None:
                    child.kill()
                child.wait()
            if subscriber is not None:
                subscriber.close()
    return {
        **summary,
        "cpu_percent": 100.0 * cpu / wall,
        **memory,
        "seconds": wall,
        "telemetry": telemetry,
        "samples_received": received,
    }
