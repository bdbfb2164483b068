"""`smlc-rover record` of a `smlc-rover demo` run (SITL in lockstep, the service, real Zenoh)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
from consumer_helpers import Cli, free_endpoint, zenoh_config_file
from test_consumers_record import read_mcap

from smlc_rover.cli import main
from smlc_rover.consumers.plots import PANELS
from smlc_rover.rig.demo import demo_service_config
from smlc_rover.telemetry.schema import decode_event, decode_sample, decode_truth

NO_SCOUTING = {"scouting": {"multicast": {"enabled": False}}}
DEMO_VEHICLE = "demo"


def test_record_a_demo_run_and_plot_it(tmp_path: Path, capsys):
    # The recorder is the Zenoh router the demo's service and its own subscriber connect to as
    # clients, so both receive every sample and the demo's count checks the recording.
    endpoint = free_endpoint()
    router = zenoh_config_file(
        tmp_path / "router.json5", {"mode": "router", "listen": {"endpoints": [endpoint]}, **NO_SCOUTING}
    )
    client = zenoh_config_file(
        tmp_path / "client.json5", {"mode": "client", "connect": {"endpoints": [endpoint]}, **NO_SCOUTING}
    )
    out = tmp_path / "demo.mcap"
    with Cli("record", "--out", out, "--zenoh-config", router, "--vehicle", DEMO_VEHICLE) as recorder:
        recorder.wait_line(lambda line: line.startswith("recording"), timeout=30)
        demo = subprocess.run(
            [
                sys.executable,
                "-m",
                "smlc_rover.cli",
                "demo",
                "--duration",
                "5",
                "--json",
                "--zenoh-config",
                str(client),
            ],
            capture_output=True,
            text=True,
            timeout=180,
        )
        recorder.proc.send_signal(signal.SIGTERM)
        status, lines, stderr = recorder.finish(timeout=15)
    assert demo.returncode == 0, demo.stderr
    assert status == 0, stderr
    received = json.loads(demo.stdout)["samples_received"]
    # 5 s at the paper's 0.01 s, less the positions the autopilot profile leaves out (15 %)
    assert received >= 350

    messages, _, _ = read_mcap(out)
    samples = [decode_sample(m[4]) for m in messages if m[0] == f"smlc/{DEMO_VEHICLE}/v1/telemetry"]
    events = [decode_event(m[4]) for m in messages if m[0] == f"smlc/{DEMO_VEHICLE}/v1/event"]
    assert [s["seq"] for s in samples] == list(range(received))
    assert lines[-1].startswith(f"wrote {received} samples and {len(events)} events")
    assert "0 samples dropped" in lines[-1]
    assert any(e["kind"] == "transition" and e["to_state"] == "ACTIVE" for e in events)
    active = [s for s in samples if s["state"] == "ACTIVE" and s["u"] is not None]
    assert all(s["k"] is not None and s["u_n"] is not None for s in active)
    slots = [round(s["time"] * 100) for s in active]  # a step per position, on the 10 ms grid
    assert slots[0] <= 2 and slots[-1] == 500 and all(b > a for a, b in zip(slots, slots[1:]))
    assert 0.05 < 1 - len(active) / 501 < 0.3  # the profile's period_skip, 0.15
    _the_truth_is_recorded_and_judged(messages, samples, lines)

    png = tmp_path / "demo.png"
    capsys.readouterr()
    assert main(["plot", str(out), "--out", str(png)]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG"
    report = capsys.readouterr().out.splitlines()
    assert report[0] == f"wrote {png} ({received} steps)"
    drawn = dict(line.strip().split(": ", 1) for line in report[1:])
    assert list(drawn) == [p.title for p in PANELS], report  # every panel: an SMLC run
    assert drawn["(a) position [m]"] == f"lead {received}, ego {received}"
    for title, label in (
        ("(f) controller gain k", "k"),
        ("(g) learning rate α", "α"),
        ("(h) parameter q", "q"),
    ):
        assert f"{label} (follow) {len(active)}" in drawn[title], report  # the ACTIVE steps, following


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x * x)))


def _the_truth_is_recorded_and_judged(messages: list, samples: list[dict], lines: list[str]) -> None:
    """The demo's SITL joins the recorder's network with its truth: the recording keeps it on
    its own channel, and the report's spacing figures are the ones the recording gives."""
    truth = [decode_truth(m[4]) for m in messages if m[0] == f"smlc/{DEMO_VEHICLE}/v1/truth"]
    assert len(truth) >= 490 and all(r["vehicle"] == DEMO_VEHICLE for r in truth)
    spacing = demo_service_config("paper-acc", "autopilot").spacing
    t = np.array([r["physics_time"] for r in truth])
    paired = [
        s
        for s in samples
        if s["state"] == "ACTIVE" and s["regime"] == "follow" and t[0] <= s["time"] <= t[-1]
    ]
    at = np.array([s["time"] for s in paired])
    believed = np.array([spacing.error(s["gap"], s["ego_speed"]) for s in paired])
    true = spacing.error(
        np.interp(at, t, [r["gap"] for r in truth]), np.interp(at, t, [r["ego_speed"] for r in truth])
    )
    verdict = next(line for line in lines if line.startswith(f"  {DEMO_VEHICLE}: spacing error"))
    assert f"over {len(paired)} ACTIVE follow samples" in verdict, verdict
    assert f"believed rms {_rms(believed):.4f} m, true rms {_rms(true):.4f} m" in verdict, verdict
    assert f"belief vs truth rms {_rms(believed - true):.4f} m" in verdict, verdict
    assert 0 < _rms(believed - true) < 0.05  # the autopilot profile's noise, not a mismatch of clocks
