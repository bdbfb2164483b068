"""Issue 12, every user-facing error is a message: encodings, closed pipes, bad durations."""

from __future__ import annotations

import subprocess
import sys

import pytest

from sitl import cli as sitl_cli
from smlc_rover import cli


@pytest.mark.parametrize("argv", [
    ["run", "--config", "{bad}", "--print-config"],
    ["simulate", "--set", "duration=inf", "--json"],
])
def test_non_utf8_or_infinite_input_is_a_message_and_exit_2(tmp_path, capsys, argv):
    bad = tmp_path / "rover.toml"
    bad.write_bytes(b"[mavlink]\nendpoint = \"\xff\xfe\"\n")
    assert cli.main([a.replace("{bad}", str(bad)) for a in argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("smlc-rover: configuration error:") and "Traceback" not in err


def test_a_non_utf8_sitl_config_is_a_message(tmp_path, capsys):
    bad = tmp_path / "sitl.toml"
    bad.write_bytes(b"scenario = \"\xff\"\n")
    assert sitl_cli.main(["--config", str(bad), "--print-config"]) == 2
    assert "not UTF-8 text (byte 0xff" in capsys.readouterr().err


@pytest.mark.parametrize("duration", ["0", "-1", "nan", "inf"])
def test_demo_duration_must_be_positive(capsys, duration):
    assert cli.main(["demo", "--duration", duration]) == 2
    assert "demo --duration: must be a positive number of seconds" in capsys.readouterr().err


def test_sitl_print_config_into_a_closed_pipe_is_not_a_traceback():
    proc = subprocess.Popen([sys.executable, "-m", "sitl", "--print-config"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    proc.stdout.close()  # the reader is gone before the config is printed (`| head`)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0
    assert "Traceback" not in err and "BrokenPipe" not in err
