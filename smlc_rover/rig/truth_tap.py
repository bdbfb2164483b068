"""The SITL's truth channel, heard by the rig: a Zenoh peer the SITL's truth publisher
connects to, and the records in a bounded queue drained in batches (demo, soak)."""

from __future__ import annotations

import json
import math
import socket
import threading
from collections import deque
from collections.abc import Sequence
from typing import Any, NamedTuple

from smlc_rover.telemetry.schema import SchemaError, decode_truth

QUEUE_MAX = 1_000_000
"""Records held between two drains; beyond it the oldest are dropped and counted."""


class TruthRecord(NamedTuple):
    """What the rig keeps of a truth record: scenario time [s], true gap [m], true speed [m/s]."""

    time: float
    gap: float
    ego_speed: float


class TruthTap:
    """A Zenoh subscriber to `{prefix}/{vehicle}/v1/truth` on its own loopback peer."""

    def __init__(self, prefix: str, vehicle: str) -> None:
        import zenoh

        from smlc_rover.ports import free_port
        from smlc_rover.telemetry.keys import vehicle_keys
        from smlc_rover.telemetry.zconfig import peer_config

        self.queue: deque[TruthRecord] = deque(maxlen=QUEUE_MAX)
        self._filed: deque[bytes] = deque(maxlen=QUEUE_MAX)
        """Payloads received, not yet decoded."""
        self.overflow = 0
        """Records dropped because nobody drained the queue in time."""
        self.refused = 0
        """Payloads on the truth key that were not a valid record of this vehicle."""
        self.latest = -math.inf
        self._cond = threading.Condition()
        self.prefix, self.vehicle = prefix, vehicle
        self.endpoint = f"tcp/127.0.0.1:{free_port(socket.SOCK_STREAM)}"
        """Where the SITL's truth publisher connects (a peer does not route between others)."""
        self._session = zenoh.open(peer_config(listen=(self.endpoint,)))
        self._sub = self._session.declare_subscriber(vehicle_keys(prefix, vehicle).truth, self._on_sample)

    def sitl_settings(self, period: float, also_connect: Sequence[str] = (), burst: int = 1) -> list[str]:
        """The SITL's `--set` items that make it publish its truth every `period` s, `burst`
        records at a time, to this tap (and to `also_connect`: e.g. the router the service
        publishes through)."""
        return [
            "truth.enabled=true",
            f"truth.vehicle_id={json.dumps(self.vehicle)}",
            f"truth.prefix={json.dumps(self.prefix)}",
            f"truth.period={period}",
            f"truth.burst={burst}",
            f"truth.connect={json.dumps([self.endpoint, *also_connect])}",
        ]

    def _on_sample(self, sample: Any) -> None:
        """File the payload; it is decoded by the reader (`take`, `wait_last`), never in Zenoh's
        thread, which in the demo shares the process with the control loop."""
        payload = sample.payload.to_bytes()
        with self._cond:
            if len(self._filed) == self._filed.maxlen:
                self.overflow += 1
            self._filed.append(payload)
            self._cond.notify_all()

    def _decoded(self) -> deque[TruthRecord]:
        """The records, once what was filed is decoded (call with the lock held); a payload
        that is not a truth record of this vehicle is counted in `refused`, never raised."""
        while self._filed:
            try:
                record = decode_truth(self._filed.popleft())
            except SchemaError:
                record = None
            if record is None or record["vehicle"] != self.vehicle:
                self.refused += 1
                continue
            if len(self.queue) == self.queue.maxlen:
                self.overflow += 1
            self.queue.append(TruthRecord(record["time"], record["gap"], record["ego_speed"]))
            self.latest = max(self.latest, record["time"])
        return self.queue

    def wait_last(self, t: float, timeout: float) -> bool:
        """Wait until a record of time >= t has arrived (the run's last one); False on timeout."""

        def arrived() -> bool:
            self._decoded()
            return self.latest >= t

        with self._cond:
            return self._cond.wait_for(arrived, timeout)

    def take(self) -> list[TruthRecord]:
        """Every record received since the last call, oldest first."""
        with self._cond:
            queue = self._decoded()
            items = list(queue)
            queue.clear()
        return items

    def close(self) -> None:
        """Undeclare the subscriber and close the session."""
        self._sub.undeclare()
        self._session.close()
