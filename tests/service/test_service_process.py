"""`smlc-rover run` as systemd runs it: a process, SIGTERM, sd_notify, checkpoints, bad config."""

import json
import os
import signal
import socket
import subprocess
import sys
import time

import pytest
from service_helpers import ScriptedVehicle, wait_for

from smlc_rover.service.demo import free_port


def write_config(tmp_path, port: int, *extra: str) -> str:
    path = tmp_path / "rover.toml"
    path.write_text("\n".join([
        "[mavlink]", f'endpoint = "udpin:127.0.0.1:{port}"', "lead_system = 2",
        "[telemetry]", "enabled = false",
        "[checkpoint]", f'path = "{tmp_path / "learned.json"}"', "period_s = 60.0",
        *extra]) + "\n")
    return str(path)


def start_service(config: str, env: dict | None = None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "smlc_rover.cli", "run", "--config", config],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, **(env or {})})


def test_sigterm_sends_zero_saves_the_checkpoint_and_exits_0_within_2_s(tmp_path):
    port = free_port()
    vehicle = ScriptedVehicle(port).start()
    proc = start_service(write_config(tmp_path, port))
    try:
        assert wait_for(lambda: sum(c.z != 0 for c in vehicle.commands) > 50, 10.0)
        sent = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=2.0) == 0
        assert time.monotonic() - sent < 2.0
        time.sleep(0.05)
        assert vehicle.commands[-1].z in (0, 0x7FFF)  # zero, then released (INT16_MAX)
        assert any(c.z == 0 for c in vehicle.commands_since(sent))
        saved = json.loads((tmp_path / "learned.json").read_text())
        assert saved["states"]["follow"]["steps"] > 0
    finally:
        proc.kill()
        vehicle.close()
    _, err = proc.communicate()
    assert "stopped" in err


def test_restart_warm_starts_from_the_checkpoint(tmp_path):
    port = free_port()
    vehicle = ScriptedVehicle(port).start()
    config = write_config(tmp_path, port)
    try:
        first = start_service(config)
        assert wait_for(lambda: len(vehicle.commands) > 100, 10.0)
        first.send_signal(signal.SIGTERM)
        assert first.wait(timeout=2.0) == 0
        steps = json.loads((tmp_path / "learned.json").read_text())["states"]["follow"]["steps"]
        second = start_service(config)
        before = len(vehicle.commands)
        assert wait_for(lambda: len(vehicle.commands) > before + 100, 10.0)
        second.send_signal(signal.SIGTERM)
        assert second.wait(timeout=2.0) == 0
        _, err = second.communicate()
        assert "warm start from" in err
        later = json.loads((tmp_path / "learned.json").read_text())["states"]["follow"]["steps"]
        assert later > steps  # it kept counting from the saved state
    finally:
        vehicle.close()


def test_checkpoint_from_another_config_is_refused(tmp_path):
    port = free_port()
    vehicle = ScriptedVehicle(port).start()
    try:
        first = start_service(write_config(tmp_path, port))
        assert wait_for(lambda: len(vehicle.commands) > 50, 10.0)
        first.send_signal(signal.SIGTERM)
        assert first.wait(timeout=2.0) == 0
        other = start_service(write_config(tmp_path, port, "[controller.smlc]", "lam = 0.7"))
        time.sleep(1.0)
        other.send_signal(signal.SIGTERM)
        assert other.wait(timeout=2.0) == 0
        _, err = other.communicate()
        assert "warm start refused" in err and "different controller configuration" in err
    finally:
        vehicle.close()


def test_sd_notify_ready_watchdog_stopping(tmp_path):
    sock_path = str(tmp_path / "notify.sock")
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    listener.bind(sock_path)
    listener.setblocking(False)
    port = free_port()
    vehicle = ScriptedVehicle(port).start()
    proc = start_service(write_config(tmp_path, port),
                         env={"NOTIFY_SOCKET": sock_path, "WATCHDOG_USEC": "200000"})
    messages: list[str] = []

    def drain() -> None:
        while True:
            try:
                messages.append(listener.recv(4096).decode())
            except BlockingIOError:
                return

    try:
        assert wait_for(lambda: drain() or any("READY=1" in m for m in messages), 10.0)
        time.sleep(0.6)
        drain()
        assert sum("WATCHDOG=1" in m for m in messages) >= 3
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=2.0) == 0
        drain()
        assert any("STOPPING=1" in m for m in messages)
    finally:
        proc.kill()
        vehicle.close()
        listener.close()


@pytest.mark.parametrize("content, fragment", [
    ("[control]\nrate_hz = 0\n", "control.rate_hz: must be finite and in 1..1000 Hz"),
    ("[mavlink]\nendpoint = \"bogus\"\n", "mavlink.endpoint"),
    ("[telemetry]\nvehicle_id = \"a/*\"\n", "telemetry.vehicle_id"),
    ("[cruise]\nset_speed = 5.0\nmax_speed = 1.0\n", "cruise.max_speed"),
    ("[nonsense]\nx = 1\n", "unknown key nonsense"),
    ("not toml [", "not valid TOML"),
])
def test_bad_config_is_a_clear_error_and_a_non_zero_exit(tmp_path, content, fragment):
    path = tmp_path / "bad.toml"
    path.write_text(content)
    proc = subprocess.run([sys.executable, "-m", "smlc_rover.cli", "run", "--config", str(path)],
                          capture_output=True, text=True, timeout=30)
    assert proc.returncode == 2
    assert fragment in proc.stderr and "Traceback" not in proc.stderr


def test_missing_config_file_is_a_clear_error(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "smlc_rover.cli", "run", "--config",
                           str(tmp_path / "absent.toml")], capture_output=True, text=True, timeout=30)
    assert proc.returncode == 2 and "absent.toml" in proc.stderr


def test_print_config_shows_the_effective_configuration(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "smlc_rover.cli", "run", "--config",
                           write_config(tmp_path, 14999), "--set", "cruise.set_speed=1.25",
                           "--print-config"], capture_output=True, text=True, timeout=30)
    assert proc.returncode == 0, proc.stderr
    config = json.loads(proc.stdout)
    assert config["cruise"]["set_speed"] == 1.25
    assert config["mavlink"]["endpoint"] == "udpin:127.0.0.1:14999"
    assert config["failsafe"]["state_timeout"] == 0.2 and config["telemetry"]["enabled"] is False
