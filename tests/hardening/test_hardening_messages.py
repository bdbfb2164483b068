"""Issue 12, every user-facing error is a message: encodings, closed pipes, bad durations."""

from __future__ import annotations

import subprocess
import sys

import pytest

from sitl import cli as sitl_cli
from smlc_rover import cli


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "--config", "{bad}", "--print-config"],
        ["simulate", "--set", "duration=inf", "--json"],
    ],
)
def test_non_utf8_or_infinite_input_is_a_message_and_exit_2(tmp_path, capsys, argv):
    bad = tmp_path / "rover.toml"
    bad.write_bytes(b'[mavlink]\nendpoint = "\xff\xfe"\n')
    assert cli.main([a.replace("{bad}", str(bad)) for a in argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("smlc-rover: configuration error:") and "Traceback" not in err


def test_a_non_utf8_sitl_config_is_a_message(tmp_path, capsys):
    bad = tmp_path / "sitl.toml"
    bad.write_bytes(b'scenario = "\xff"\n')
    assert sitl_cli.main(["--config", str(bad), "--print-config"]) == 2
    assert "not UTF-8 text (byte 0xff" in capsys.readouterr().err


@pytest.mark.parametrize("duration", ["0", "-1", "nan", "inf"])
def test_demo_duration_must_be_positive(capsys, duration):
    assert cli.main(["demo", "--duration", duration]) == 2
    assert "demo --duration: must be a positive number of seconds" in capsys.readouterr().err


def test_sitl_print_config_into_a_closed_pipe_is_not_a_traceback():
    proc = subprocess.Popen(
        [sys.executable, "-m", "sitl", "--print-config"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    proc.stdout.close()  # the reader is gone before the config is printed (`| head`)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0
    assert "Traceback" not in err and "BrokenPipe" not in err


@pytest.mark.parametrize("content", [bytes(range(256)) * 4, b"t,x\n0,\xff\n1,2\n"])
def test_a_binary_or_non_utf8_lead_csv_is_a_message(tmp_path, capsys, content):
    csv = tmp_path / "lead.csv"
    csv.write_bytes(content)
    assert cli.main(["simulate", "--lead-csv", str(csv), "--json"]) == 2
    assert f"lead CSV {csv}: not a UTF-8 text CSV" in capsys.readouterr().err
    assert sitl_cli.main(["--lead-csv", str(csv), "--duration", "0.1", "--quiet"]) == 2
    assert f"lead CSV {csv}: not a UTF-8 text CSV" in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["simulate", "--plot", "{missing}/run.png"], "--plot {missing}/run.png: directory"),
        (["simulate", "--csv", "{tmp}"], "--csv {tmp}: is a directory"),
        (["demo", "--plot", "{missing}/demo.png"], "--plot {missing}/demo.png: directory"),
        (["demo", "--zenoh-config", "{tmp}/none.json5"], "demo --zenoh-config: zenoh config file"),
        (["plot", "{tmp}/in.csv", "--out", "{missing}/p.png"], "--out {missing}/p.png: directory"),
        (["simulate", "--set", "control_period=10"], "control_period: must be finite and in"),
    ],
)
def test_bad_paths_and_settings_are_messages_before_any_run(tmp_path, capsys, argv, message):
    (tmp_path / "in.csv").write_text("t,x\n0,0\n1,1\n")
    fill = {"{missing}": str(tmp_path / "missing"), "{tmp}": str(tmp_path)}
    for key, value in fill.items():
        argv = [a.replace(key, value) for a in argv]
        message = message.replace(key, value)
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_simulate_metrics_are_never_null_without_a_reason():
    import numpy as np

    from smlc_rover.sim.metrics import compute_metrics

    t = np.arange(0.0, 3.0, 0.01)
    diverged = np.where(t < 2.0, 1.0, np.nan)
    cols = {
        "t": t,
        "e": diverged,
        "u": np.ones_like(t),
        "u_c": np.ones_like(t),
        "u_n": np.zeros_like(t),
        "gap": diverged,
        "k": np.full_like(t, np.nan),
        "alpha": np.full_like(t, np.nan),
        "q": np.full_like(t, np.nan),
        "saturated": np.zeros_like(t),
    }
    metrics = compute_metrics(cols, 3.0, 0.5)
    nulls = [k for k, v in metrics.items() if v is None or (isinstance(v, float) and not np.isfinite(v))]
    assert {"rms_error", "min_gap_m", "collided", "k_final"} <= set(nulls)
    assert set(nulls) <= set(metrics["null_reasons"])
    assert "diverged" in metrics["null_reasons"]["rms_error"]
    assert "does not report k" in metrics["null_reasons"]["k_final"]
