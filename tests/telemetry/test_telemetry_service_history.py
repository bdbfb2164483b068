"""The service itself (a thread, against the service tests' scripted vehicle over UDP) and a
dashboard that starts 5 s of vehicle time late, then sees the service restart.

The scripted vehicle sends its state at 100 Hz of its own clock (time_boot_ms); every
wait is on its count of states sent or on what the subscriber holds.
"""

from __future__ import annotations

import socket
import sys
import threading
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "service"))
from service_helpers import VEHICLE_ID, ScriptedVehicle, bound_port, service_config, wait_for  # noqa: E402

from smlc_rover.ports import free_port  # noqa: E402
from smlc_rover.service.loop import ControlService  # noqa: E402
from smlc_rover.telemetry import TelemetrySubscriber  # noqa: E402
from smlc_rover.telemetry.zconfig import consumer_config, peer_config  # noqa: E402

START_UP = [("transition", "ACTIVE", None), ("log", None, "lead acquired")]
LATE_STATES = 500  # 5 s of the vehicle's time at 100 Hz
# The scripted vehicle and the service run on the wall clock: on a loaded runner either can
# pause past the staleness (0.2 s) or delivery (0.5 s) failsafe, which this test is not about
# (test_service_failsafes is).
PATIENT = ("failsafe.state_timeout=2.0", "failsafe.delivery_timeout=2.0")


class Service:
    """One run of the service on `endpoint`, with a scripted vehicle driving it."""

    def __init__(self, endpoint: str) -> None:
        self.service = ControlService(
            service_config(0, *PATIENT), zenoh_config=peer_config(listen=(endpoint,))
        )
        self.thread = threading.Thread(target=self.service.run, daemon=True)
        self.thread.start()
        self.vehicle = ScriptedVehicle(bound_port(self.service)).start()

    def stop(self) -> None:
        self.service.stop()
        self.thread.join(timeout=10)
        self.vehicle.close()


def what(events: list[dict]) -> list[tuple]:
    return [(e["kind"], e.get("to_state"), e.get("message")) for e in events]


def run_start(events: list[dict]) -> list[dict]:
    """A run's events less a first STANDBY "no vehicle state yet": on a loaded runner the
    service can read the vehicle's first heartbeat a step before its first state."""
    if events[:1] and what(events[:1]) == [("transition", "STANDBY", None)]:
        assert events[0]["reason"] == "no vehicle state yet", events[0]
        return events[1:]
    return events


def seqs_of(items: list[dict]) -> list[int]:
    return [item["seq"] for item in items]


def test_a_late_dashboard_gets_the_run_so_far_and_a_restart_arrives_whole():
    endpoint = f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    first = Service(endpoint)
    second = sub = None
    try:
        assert wait_for(lambda: first.vehicle.states_sent >= LATE_STATES, timeout=30)
        sub = TelemetrySubscriber(consumer_config((endpoint,)), vehicle=VEHICLE_ID)
        assert sub.wait_until(
            lambda: len(run_start(sub.events())) >= 2 and len(sub.samples()) >= 500, timeout=10
        ), (len(sub.events()), len(sub.samples()))
        events = sub.events()
        assert what(run_start(events)) == START_UP and seqs_of(events) == list(range(len(events)))
        cached = [s["seq"] for s in sub.samples()]
        assert cached == list(range(cached[0], cached[-1] + 1))  # the cache, then live: no gap
        assert sub.samples()[0]["time"] >= 0 and sub.samples()[-1]["time"] >= 4.9
        assert sub.samples()[-1]["state"] == "ACTIVE"  # the current state, at once

        first.stop()
        assert sub.wait_alive(VEHICLE_ID, present=False, timeout=10)
        # The token's removal can overtake the run's last payloads: wait for them by count.
        sent = first.service.telemetry.stats()
        assert sub.wait_until(
            lambda: (
                sub.samples()[-1]["seq"] == sent["samples"] - 1
                and sub.events()[-1]["seq"] == sent["events"] - 1
            ),
            timeout=10,
        )
        stopping = sub.events()[-1]
        assert (stopping["kind"], stopping["message"]) == ("log", "service stopping")
        assert all(e["from_state"] != e["to_state"] for e in sub.events() if e["kind"] == "transition")
        before, first_events = len(sub.samples()), len(sub.events())

        second = Service(endpoint)  # a restart: the same endpoint, a new run
        assert wait_for(lambda: second.vehicle.states_sent >= 100, timeout=30)
        assert sub.wait_until(lambda: len(run_start(sub.events()[first_events:])) >= 2, timeout=10), what(
            sub.events()
        )
        run = sub.events()[first_events:]
        assert what(run_start(run)) == START_UP and seqs_of(run) == list(range(len(run)))
        assert sub.wait_until(lambda: len(sub.samples()) - before >= 100, timeout=10)
        seqs = [s["seq"] for s in sub.samples()[before:]]
        assert seqs == list(range(len(seqs)))  # from seq 0, nothing of its start lost
        assert sub.misses == {}
    finally:
        for run in (first, second):
            if run is not None:
                run.stop()
        if sub is not None:
            sub.close()
