"""`smlc-rover run` as systemd runs it: a process, SIGTERM, sd_notify, checkpoints, bad config.

Each service binds port 0 and its start-up line names the port it got (and comes after the
signal handlers are installed): tests wait on that line, never on a fixed sleep.
"""

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time

import pytest
from process_helpers import Cli
from service_helpers import ScriptedVehicle, wait_for

WATCHDOG_USEC = 200_000


def write_config(tmp_path, *extra: str, port: int = 0) -> str:
    path = tmp_path / "rover.toml"
    path.write_text(
        "\n".join(
            [
                "[mavlink]",
                f'endpoint = "udpin:127.0.0.1:{port}"',
                "lead_system = 2",
                "[telemetry]",
                "enabled = false",
                "[checkpoint]",
                f'path = "{tmp_path / "learned.json"}"',
                "period_s = 60.0",
                *extra,
            ]
        )
        + "\n"
    )
    return str(path)


def start_service(config: str, env: dict | None = None) -> tuple[Cli, int]:
    """`smlc-rover run` and the UDP port it bound, once it is up (signal handlers installed)."""
    service = Cli("run", "--config", config, watch="stderr", env={**os.environ, **(env or {})})
    line = service.wait_line(lambda text: "waiting for vehicle" in text, timeout=30)
    port = re.search(r"bound 127\.0\.0\.1:(\d+)", line)
    assert port, line
    return service, int(port.group(1))


def stop(service: Cli) -> tuple[int, str]:
    """SIGTERM; the exit status (within 2 s) and everything it logged."""
    service.proc.send_signal(signal.SIGTERM)
    status, lines, _ = service.finish(timeout=2.0)
    return status, "\n".join(lines)


def test_sigterm_sends_zero_saves_the_checkpoint_and_exits_0_within_2_s(tmp_path):
    service, port = start_service(write_config(tmp_path))
    vehicle = ScriptedVehicle(port).start()
    try:
        assert wait_for(lambda: sum(c.z != 0 for c in vehicle.commands) > 50, 10.0)
        sent = time.monotonic()
        status, log = stop(service)
        assert status == 0
        assert time.monotonic() - sent < 2.0
        assert wait_for(lambda: vehicle.commands[-1].z == 0x7FFF, 1.0)  # zero, then released
        assert any(c.z == 0 for c in vehicle.commands_since(sent))
        saved = json.loads((tmp_path / "learned.json").read_text())
        assert saved["states"]["follow"]["steps"] > 0
    finally:
        service.__exit__()
        vehicle.close()
    assert "stopped" in log


def test_restart_warm_starts_from_the_checkpoint(tmp_path):
    config = write_config(tmp_path)
    first, port = start_service(config)
    vehicle = ScriptedVehicle(port).start()
    try:
        assert wait_for(lambda: len(vehicle.commands) > 100, 10.0)
        assert stop(first)[0] == 0
        steps = json.loads((tmp_path / "learned.json").read_text())["states"]["follow"]["steps"]
        # The second service binds the same port: the vehicle keeps sending there.
        second, _ = start_service(write_config(tmp_path, port=port))
        before = len(vehicle.commands)
        assert wait_for(lambda: len(vehicle.commands) > before + 100, 10.0)
        status, log = stop(second)
        assert status == 0
        assert "warm start from" in log
        later = json.loads((tmp_path / "learned.json").read_text())["states"]["follow"]["steps"]
        assert later > steps  # it kept counting from the saved state
    finally:
        vehicle.close()


def test_checkpoint_from_another_config_is_refused(tmp_path):
    first, port = start_service(write_config(tmp_path))
    vehicle = ScriptedVehicle(port).start()
    try:
        assert wait_for(lambda: len(vehicle.commands) > 50, 10.0)
        assert stop(first)[0] == 0
        other, _ = start_service(write_config(tmp_path, "[controller.smlc]", "lam = 0.7"))
        status, log = stop(other)
        assert status == 0
        assert "warm start refused" in log and "different controller configuration" in log
    finally:
        vehicle.close()


def test_sd_notify_ready_watchdog_stopping(tmp_path):
    sock_path = str(tmp_path / "notify.sock")
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    listener.bind(sock_path)
    listener.settimeout(10.0)
    service, port = start_service(
        write_config(tmp_path), env={"NOTIFY_SOCKET": sock_path, "WATCHDOG_USEC": str(WATCHDOG_USEC)}
    )
    vehicle = ScriptedVehicle(port).start()
    messages: list[str] = []

    def until(fragment: str, count: int = 1) -> None:
        while sum(fragment in m for m in messages) < count:
            messages.append(listener.recv(4096).decode())  # times out: the test fails

    try:
        until("READY=1")
        until("WATCHDOG=1", count=3)  # fed from the loop, at least every WATCHDOG_USEC / 2
        service.proc.send_signal(signal.SIGTERM)
        until("STOPPING=1")
        assert service.finish(timeout=2.0)[0] == 0
    finally:
        service.__exit__()
        vehicle.close()
        listener.close()


@pytest.mark.parametrize(
    "content, fragment",
    [
        ("[control]\nrate_hz = 0\n", "control.rate_hz: must be finite and in 1..1000 Hz"),
        ('[mavlink]\nendpoint = "bogus"\n', "mavlink.endpoint"),
        ('[telemetry]\nvehicle_id = "a/*"\n', "telemetry.vehicle_id"),
        ("[cruise]\nset_speed = 5.0\nmax_speed = 1.0\n", "cruise.max_speed"),
        ("[nonsense]\nx = 1\n", "unknown key nonsense"),
        ("not toml [", "not valid TOML"),
    ],
)
def test_bad_config_is_a_clear_error_and_a_non_zero_exit(tmp_path, content, fragment):
    path = tmp_path / "bad.toml"
    path.write_text(content)
    proc = subprocess.run(
        [sys.executable, "-m", "smlc_rover.cli", "run", "--config", str(path)],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert proc.returncode == 2
    assert fragment in proc.stderr and "Traceback" not in proc.stderr


def test_missing_config_file_is_a_clear_error(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "smlc_rover.cli", "run", "--config", str(tmp_path / "absent.toml")],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert proc.returncode == 2 and "absent.toml" in proc.stderr


def test_print_config_shows_the_effective_configuration(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "smlc_rover.cli",
            "run",
            "--config",
            write_config(tmp_path, port=14999),
            "--set",
            "cruise.set_speed=1.25",
            "--print-config",
        ],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert proc.returncode == 0, proc.stderr
    config = json.loads(proc.stdout)
    assert config["cruise"]["set_speed"] == 1.25
    assert config["mavlink"]["endpoint"] == "udpin:127.0.0.1:14999"
    assert config["failsafe"]["state_timeout"] == 0.2 and config["telemetry"]["enabled"] is False


def test_a_checkpoint_in_a_missing_directory_is_refused_at_start(tmp_path):
    path = tmp_path / "rover.toml"
    path.write_text(f'[checkpoint]\npath = "{tmp_path / "absent" / "learned.json"}"\n')
    proc = subprocess.run(
        [sys.executable, "-m", "smlc_rover.cli", "run", "--config", str(path)],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert proc.returncode == 2
    assert "checkpoint.path" in proc.stderr and "does not exist" in proc.stderr
    assert "Traceback" not in proc.stderr
