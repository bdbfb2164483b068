"""The simulator's true state on Zenoh, beside the service's belief: the `truth` channel.

Key `{prefix}/{vehicle}/v1/truth` (the service's telemetry keys, sitl config `truth.*`):
one JSON object per `truth.period` of scenario time, from the world as it was stepped,
never from a sensor. Consumers compare it with the service's samples to judge the
controller by what happened, not by what it believed. Its fields, units and meanings are
`smlc_rover.telemetry.schema.TRUTH_FIELDS`.
"""

from __future__ import annotations

import json
import logging
import time
from typing import Any

import zenoh

from sitl.config import TruthConfig
from sitl.world import Sample
from smlc_rover.telemetry.keys import vehicle_keys
from smlc_rover.telemetry.zconfig import peer_config

log = logging.getLogger("sitl")


_encode = json.JSONEncoder(allow_nan=False).encode
"""json.dumps(record, allow_nan=False) without building an encoder per call (json.dumps
makes a new one whenever an option differs from its defaults)."""


def truth_payload(record: dict[str, Any]) -> bytes:
    """A truth record as the channel carries it: its JSON text (ASCII: `ensure_ascii`), as
    bytes, so Zenoh takes it without converting a str (the same bytes, the same encoding)."""
    return _encode(record).encode()


def truth_record(seq: int, vehicle: str, physics_time: float, sample: Sample) -> dict[str, Any]:
    """One truth payload from a world sample (fields and units: TRUTH_FIELDS)."""
    (x, v, a), (lx, lv, la) = sample.ego, sample.lead
    return {
        "seq": seq,
        "vehicle": vehicle,
        "time": sample.t,
        "physics_time": physics_time,
        "wall_time": time.time(),
        "ego_position": x,
        "ego_speed": v,
        "ego_accel": a,
        "lead_position": lx,
        "lead_speed": lv,
        "lead_accel": la,
        "gap": lx - x,
        "throttle": sample.throttle,
    }


class TruthPublisher:
    """Puts the truth every `config.period` of scenario time, `config.burst` records at a time
    (a put wakes Zenoh's sending thread, tens of microseconds on a VM; puts back to back
    share one wake); never blocks the simulation."""

    def __init__(self, config: TruthConfig) -> None:
        self.config = config
        self.key = vehicle_keys(config.prefix, config.vehicle_id).truth
        self.session = zenoh.open(peer_config(listen=config.listen, connect=config.connect))
        self.publisher = self.session.declare_publisher(
            self.key, congestion_control=zenoh.CongestionControl.DROP
        )
        self.seq = 0
        self._next = 0.0
        self._held: list[bytes] = []
        """Records made and not put yet (fewer than a burst)."""
        log.info("truth on %s", self.key)

    def publish(self, physics_time: float, sample: Sample) -> None:
        """Put this state if a period has passed since the last one (or the scenario restarted)."""
        if sample.t + 1e-9 < self._next - self.config.period:  # a new world: time went back
            self._next = 0.0
        if sample.t + 1e-9 < self._next:
            return
        record = truth_record(self.seq, self.config.vehicle_id, physics_time, sample)
        self._held.append(truth_payload(record))
        if len(self._held) >= self.config.burst:
            self.flush()
        self.seq += 1
        self._next += self.config.period

    def flush(self) -> None:
        """Put the records held, oldest first."""
        for payload in self._held:
            self.publisher.put(payload)
        self._held.clear()

    def close(self) -> None:
        """Put what is held, undeclare and close the session."""
        self.flush()
        self.publisher.undeclare()
        self.session.close()
