"""The simulator's true state on Zenoh, beside the service's belief: the `truth` channel.

Key `{prefix}/{vehicle}/v1/truth` (the service's telemetry keys, sitl config `truth.*`):
one JSON object per `truth.period` of scenario time, from the world as it was stepped,
never from a sensor. Consumers compare it with the service's samples to judge the
controller by what happened, not by what it believed. Fields (TRUTH_FIELDS):

    seq            per-publisher counter from 0
    vehicle        the vehicle id of the key
    time           scenario time [s] (the lead trajectory's clock, 0 when the scenario starts)
    physics_time   physics time [s] since the autopilot (re)started (JSON backend), else = time
    wall_time      Unix time [s] when the state was computed (aligns it with other streams)
    ego_position, ego_speed, ego_accel      the rover's true front bumper [m, m/s, m/s^2]
    lead_position, lead_speed, lead_accel   the lead's true rear bumper [m, m/s, m/s^2]
    gap            lead_position - ego_position [m]
    throttle       the throttle the plant applied in [-1, 1] (0 while braking)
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

TRUTH_LEAF = "truth"
TRUTH_FIELDS = (
    "seq",
    "vehicle",
    "time",
    "physics_time",
    "wall_time",
    "ego_position",
    "ego_speed",
    "ego_accel",
    "lead_position",
    "lead_speed",
    "lead_accel",
    "gap",
    "throttle",
)


def truth_key(prefix: str, vehicle: str) -> str:
    """`{prefix}/{vehicle}/v1/truth` (validated as the telemetry keys are)."""
    return f"{vehicle_keys(prefix, vehicle).base}/{TRUTH_LEAF}"


def truth_record(seq: int, vehicle: str, physics_time: float, sample: Sample) -> dict[str, Any]:
    """One truth payload from a world sample (fields and units as TRUTH_FIELDS)."""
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
    """Puts the truth every `config.period` of scenario time; never blocks the simulation."""

    def __init__(self, config: TruthConfig) -> None:
        self.config = config
        self.key = truth_key(config.prefix, config.vehicle_id)
        self.session = zenoh.open(peer_config(listen=config.listen, connect=config.connect))
        self.publisher = self.session.declare_publisher(
            self.key, congestion_control=zenoh.CongestionControl.DROP
        )
        self.seq = 0
        self._next = 0.0
        log.info("truth on %s", self.key)

    def publish(self, physics_time: float, sample: Sample) -> None:
        """Put this state if a period has passed since the last one (or the scenario restarted)."""
        if sample.t + 1e-9 < self._next - self.config.period:  # a new world: time went back
            self._next = 0.0
        if sample.t + 1e-9 < self._next:
            return
        record = truth_record(self.seq, self.config.vehicle_id, physics_time, sample)
        self.publisher.put(json.dumps(record, allow_nan=False))
        self.seq += 1
        self._next += self.config.period

    def close(self) -> None:
        """Undeclare and close the session."""
        self.publisher.undeclare()
        self.session.close()
