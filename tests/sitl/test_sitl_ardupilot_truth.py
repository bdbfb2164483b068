"""The JSON backend's truth channel over a real Zenoh session on loopback (scouting off)."""

from __future__ import annotations

import json
import socket
import threading

import pytest
import zenoh
from ardupilot_peer import ArduPilotPeer

from smlc_rover.ports import free_port
from smlc_rover.telemetry.keys import vehicle_keys
from smlc_rover.telemetry.schema import TRUTH_FIELDS, decode_truth
from smlc_rover.telemetry.zconfig import peer_config

FULL = {3: 2000}


def test_truth_records_carry_the_true_state_once_per_period(start_json) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    records: list[dict] = []
    enough = threading.Event()

    def on_sample(sample: zenoh.Sample) -> None:
        records.append(json.loads(sample.payload.to_bytes()))
        if len(records) >= 20:
            enough.set()

    with zenoh.open(peer_config(listen=(endpoint,))) as session:
        sub = session.declare_subscriber(vehicle_keys("smlc", "ap").truth, on_sample)
        backend = start_json(
            "truth.enabled=true",
            'truth.vehicle_id="ap"',
            f'truth.connect=["{endpoint}"]',
            "truth.period=0.01",
        )
        ap = ArduPilotPeer(backend.local_port, rate=400)
        try:
            count = 0
            while not enough.is_set() and count < 40000:
                ap.exchange(count, FULL)
                count += 1
        finally:
            ap.close()
        sub.undeclare()
    assert enough.is_set(), "no truth arrived"
    first = records[0]
    assert set(first) == {f.name for f in TRUTH_FIELDS} and first["vehicle"] == "ap"
    assert decode_truth(first) == first
    times = [r["time"] for r in records[1:]]  # the first frame's, then one per 0.01 s grid
    assert all(b - a == pytest.approx(0.01, abs=1e-6) for a, b in zip(times, times[1:]))
    for r in records:
        assert r["gap"] == pytest.approx(r["lead_position"] - r["ego_position"])
        assert r["throttle"] == 1.0 and r["physics_time"] == pytest.approx(r["time"], abs=1e-9)
