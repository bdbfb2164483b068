"""MAVProxy connects and shows the vehicle, its mode and its parameters (skipped without it).

MAVProxy is not a dependency: `pip install MAVProxy` to run this test.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from sitl_helpers import until

from sitl.autopilot import HOLD

_BESIDE = Path(sys.executable).with_name("mavproxy.py")
MAVPROXY = shutil.which("mavproxy.py") or (str(_BESIDE) if _BESIDE.exists() else None)


@pytest.mark.skipif(MAVPROXY is None, reason="MAVProxy is not installed")
def test_mavproxy_shows_vehicle_mode_and_parameters(start_sitl, tmp_path) -> None:
    running = start_sitl()
    ep = running.endpoint
    proc = subprocess.Popen(
        [MAVPROXY, f"--master=udpout:127.0.0.1:{running.port}", "--target-system", "1"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        cwd=tmp_path,
    )

    def say(*commands: str) -> None:
        proc.stdin.write("".join(c + "\n" for c in commands))
        proc.stdin.flush()

    output: list[str] = []
    reader = threading.Thread(target=lambda: output.extend(proc.stdout), daemon=True)
    reader.start()
    expected = (
        "Detected vehicle 1:1",
        "Received 35 parameters",
        "SIM_MASS         12.0",
        "AP: Mode HOLD",
        "AP: Armed",
        "HOLD>",
    )
    try:
        deadline = time.monotonic() + 30
        while ep.world.vehicle.mass != 12.0 and time.monotonic() < deadline:
            say("param set SIM_MASS 12")  # refused by MAVProxy until it has the parameters
            until(lambda: ep.world.vehicle.mass == 12.0, timeout=1.0)
        # MAVProxy's own copy changes when the SITL's PARAM_VALUE reply reaches it: ask until then.
        shown = lambda: "SIM_MASS         12.0" in "".join(output)  # noqa: E731
        while not shown() and time.monotonic() < deadline:
            say("param show SIM_MASS")
            until(shown, timeout=1.0)
        say("mode HOLD", "arm throttle")
        assert until(lambda: ep.autopilot.mode == HOLD and ep.autopilot.armed, timeout=10)
        # Wait for MAVProxy to print what it saw (the next HEARTBEAT shows mode and arming).
        assert until(lambda: all(text in "".join(output) for text in expected), timeout=30), "".join(output)
    finally:
        proc.stdin.close()  # MAVProxy ends on SIGTERM once its input is closed
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:  # it took longer once on a loaded runner: not our test
            proc.kill()
            proc.wait()
    assert ep.world.vehicle.mass == 12.0
