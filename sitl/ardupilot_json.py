"""ArduPilot SITL's JSON physics protocol: binary servo frames in, one JSON state line out. Pure.

Checked against ArduPilot's libraries/SITL/SIM_JSON.cpp, SIM_JSON.h and
libraries/SITL/examples/JSON/readme.md (several releases of each):

- Servo packet, little-endian, no padding: uint16 magic, uint16 frame_rate, uint32
  frame_count, uint16 pwm[16] (magic 18458, 40 bytes) or pwm[32] (magic 29569, 72 bytes,
  sent when 32 servo channels are enabled). pwm[0] is SERVO1. ArduPilot sends 0 on
  channels it does not drive.
- frame_count is the number of answers ArduPilot has parsed: it starts at 0 with ArduPilot,
  and a frame resent while ArduPilot waits for an answer keeps its count (recv_fdm resends
  once its wait passes 1000 ms; the readme says 10 s).
- Reply: ArduPilot appends what arrives to a buffer, turns every '\\n' into NUL and parses
  the text between the last two NULs, so each state is preceded and followed by '\\n'.
- parse_sensors finds each key with strstr and reads its value at strlen(key) + 2 past the
  match, i.e. right after `"key":`; older releases read vectors with
  sscanf("[%f, %f, %f]"), which fails on a space before '['. So: compact JSON, no spaces.
  Newer releases parse strict JSON, where a NaN or Infinity rejects the whole packet: every
  number sent here is finite.
- Required: timestamp (physics time [s]; a smaller one than the last is a "physics reset"),
  imu.gyro [rad/s] and imu.accel_body [m/s^2] in the body frame (specific force: z reads
  -g at rest), velocity (NED [m/s]), position (NED [m] from home) and attitude (Euler
  [rad]) or quaternion ([w, x, y, z]; used when both arrive). Optional: rng_1..rng_6 [m]
  for SITL rangefinders (RNGFNDn_TYPE 100 reads rng_n), rc.rc_1.. RC inputs [us].
- Both attitude and quaternion are sent: between ArduPilot PRs #31543 and #33342
  recv_fdm copied rangefinder readings by the key bits 7..12, which the added
  latitude/longitude/altitude keys had shifted onto attitude, quaternion, velocity and
  rng_1..rng_3; in those releases rng_1 reaches the first rangefinder only when the
  "attitude" key is present.
"""

from __future__ import annotations

import json
import math
import struct
from dataclasses import dataclass
from typing import Literal

from sitl.autopilot import pwm_to_throttle
from sitl.config import HomeConfig, SensorConfig
from sitl.mavlink_out import GRAVITY
from sitl.world import Sample

MAGIC_16, MAGIC_32 = 18458, 29569
PACKETS = {MAGIC_16: struct.Struct("<HHI16H"), MAGIC_32: struct.Struct("<HHI32H")}
_MAGIC = struct.Struct("<H")
PWM_DRIVEN = (800, 2200)
"""PWM [us] outside this band is a channel ArduPilot does not drive: the throttle is neutral."""
RC_NEUTRAL = 1500
RC_CHANNELS = 4

PacketKind = Literal["foreign", "malformed"]


class PacketError(ValueError):
    """A datagram that is not a servo frame: `kind` foreign (not ArduPilot's) or malformed."""

    def __init__(self, kind: PacketKind, reason: str) -> None:
        super().__init__(reason)
        self.kind: PacketKind = kind


@dataclass(frozen=True, slots=True)
class ServoFrame:
    """One servo frame: the physics rate ArduPilot asks for, its frame count, the PWM [us]."""

    frame_rate: int
    frame_count: int
    pwm: tuple[int, ...]

    def throttle(self, channel: int) -> float | None:
        """Throttle in [-1, 1] on servo `channel` (1-based; 1500 us = 0); None if not in the frame."""
        if channel > len(self.pwm):
            return None
        pwm = self.pwm[channel - 1]
        if not PWM_DRIVEN[0] <= pwm <= PWM_DRIVEN[1]:
            return 0.0
        return pwm_to_throttle(pwm)


def decode_servo(data: bytes) -> ServoFrame:
    """The servo frame in one datagram; PacketError for anything else."""
    if len(data) < _MAGIC.size:
        raise PacketError("foreign", f"{len(data)} bytes: too short for a magic number")
    (magic,) = _MAGIC.unpack_from(data)
    packet = PACKETS.get(magic)
    if packet is None:
        raise PacketError("foreign", f"magic {magic} is not a servo frame's (18458 or 29569)")
    if len(data) != packet.size:
        raise PacketError("malformed", f"magic {magic} needs {packet.size} bytes, got {len(data)}")
    _, frame_rate, frame_count, *pwm = packet.unpack(data)
    if frame_rate == 0:
        raise PacketError("malformed", "frame_rate 0")
    return ServoFrame(frame_rate, frame_count, tuple(pwm))


def encode_servo(frame: ServoFrame) -> bytes:
    """The datagram ArduPilot sends for `frame` (16 or 32 channels): for peers and tests."""
    magic = MAGIC_16 if len(frame.pwm) == 16 else MAGIC_32
    return PACKETS[magic].pack(magic, frame.frame_rate, frame.frame_count, *frame.pwm)


def range_reading(sample: Sample, sensor: SensorConfig) -> float:
    """What the forward rangefinder reads [m]: the measured gap, beyond its maximum when blind.

    A lead out of sight (dropout) or a failed sensor (NaN) reads range_max + 1, which
    ArduPilot reports as out of range (with RNGFND1_MAX = range_max): no lead.
    """
    beyond = sensor.range_max + 1.0
    gap = sample.range_measured
    if not sample.lead_visible or not math.isfinite(gap):
        return beyond
    return min(max(gap, 0.0), beyond)


def state_line(
    timestamp: float, sample: Sample, home: HomeConfig, sensor: SensorConfig, rc_neutral: bool
) -> bytes:
    """The JSON state ArduPilot parses for one frame, '\\n'-framed, from the sample's true ego.

    The rover drives level along the track heading: body x forward, so accel_body is
    (a, 0, -g) and gyro is zero. ArduPilot adds its own sensor models (SIM_* noise).
    """
    x, v, a = sample.ego
    heading = math.radians(home.heading)
    c, s = math.cos(heading), math.sin(heading)
    state: dict[str, object] = {
        "timestamp": timestamp,
        "imu": {"gyro": [0.0, 0.0, 0.0], "accel_body": [a, 0.0, -GRAVITY]},
        "position": [x * c, x * s, 0.0],
        "velocity": [v * c, v * s, 0.0],
        "quaternion": [math.cos(heading / 2.0), 0.0, 0.0, math.sin(heading / 2.0)],
        "attitude": [0.0, 0.0, math.remainder(heading, 2.0 * math.pi)],
        "rng_1": range_reading(sample, sensor),
    }
    if rc_neutral:
        state["rc"] = {f"rc_{i}": RC_NEUTRAL for i in range(1, RC_CHANNELS + 1)}
    text = json.dumps(state, separators=(",", ":"), allow_nan=False)
    return b"\n" + text.encode("ascii") + b"\n"
