"""Hostile MAVLink input for `smlc-rover fuzz`: random bytes, mutated frames, replays.

Mutated frames keep a valid CRC half of the time (the CRC is recomputed with the message's
CRC_EXTRA after the payload is mutated), so random field values reach the decoders and the
handlers instead of stopping at the checksum. Replays are earlier valid frames sent again.
"""

from __future__ import annotations

import random
from collections import deque
from collections.abc import Callable

from pymavlink import mavutil

from smlc_rover.mavlink.untyped import Codec, Message

mavlink = mavutil.mavlink
HEADER_V2 = 10
REPLAY_MEMORY = 512
Encoder = Callable[[Codec], Message]


def _with_crc(frame: bytearray) -> bytes:
    """`frame` (MAVLink 2, unsigned) with its checksum recomputed for its message id."""
    if len(frame) < HEADER_V2:
        return bytes(frame)
    length, msg_id = frame[1], frame[7] | frame[8] << 8 | frame[9] << 16
    entry = mavlink.mavlink_map.get(msg_id)
    if entry is None or len(frame) < HEADER_V2 + length + 2:
        return bytes(frame)
    crc = mavlink.x25crc(bytes(frame[1 : HEADER_V2 + length]))
    crc.accumulate(bytes([entry.crc_extra]))
    frame[HEADER_V2 + length : HEADER_V2 + length + 2] = crc.crc.to_bytes(2, "little")
    return bytes(frame)


class FrameMaker:
    """Random, mutated and replayed frames from a corpus of valid ones."""

    def __init__(self, rng: random.Random, corpus: list[bytes]) -> None:
        self.rng = rng
        self.corpus = corpus
        self.history: deque[bytes] = deque(maxlen=REPLAY_MEMORY)
        self.kinds = {"random": 0, "mutated": 0, "replayed": 0}

    def remember(self, frame: bytes) -> None:
        """A valid frame sent earlier: material for replays."""
        self.history.append(frame)

    def next(self) -> bytes:
        """One hostile datagram: a random, mutated or replayed frame (or several at once)."""
        roll = self.rng.random()
        if roll < 0.2:
            self.kinds["random"] += 1
            return self.rng.randbytes(self.rng.randint(1, 300))
        if roll < 0.35 and self.history:
            self.kinds["replayed"] += 1
            return self.rng.choice(self.history)
        self.kinds["mutated"] += 1
        return self._mutated(bytearray(self.rng.choice(self.corpus)))

    def _mutated(self, frame: bytearray) -> bytes:
        """A corpus frame with flipped bytes, a cut, an extension or a changed header."""
        rng = self.rng
        how = rng.randrange(5)
        if how == 0:  # random payload bytes
            for _ in range(rng.randint(1, 8)):
                if len(frame) > HEADER_V2:
                    frame[rng.randrange(HEADER_V2, len(frame))] = rng.randrange(256)
        elif how == 1:  # truncated
            frame = frame[: rng.randrange(1, len(frame))]
        elif how == 2:  # extended with junk
            frame += rng.randbytes(rng.randint(1, 40))
        elif how == 3:  # header fields: length, flags, sequence, system, component, id
            frame[rng.randrange(1, HEADER_V2)] = rng.randrange(256)
        else:  # a run of valid and mutated frames in one datagram
            return b"".join(
                rng.choice((bytes, self._mutated))(bytearray(rng.choice(self.corpus)))
                for _ in range(rng.randint(2, 6))
            )
        return _with_crc(frame) if rng.random() < 0.5 else bytes(frame)


def corpus_of(system: int, component: int, encoders: list[Encoder]) -> list[bytes]:
    """Valid MAVLink 2 frames of `encoders` as sent by system/component."""
    mav = mavlink.MAVLink(None, system, component)
    return [bytes(encode(mav).pack(mav)) for encode in encoders]


def vehicle_corpus() -> list[bytes]:
    """What an autopilot (1) and a lead (2) send: the service's input."""
    vehicle: list[Encoder] = [
        lambda m: m.heartbeat_encode(10, 3, 0xC1, 0, 4),
        lambda m: m.attitude_encode(1000, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0),
        lambda m: m.local_position_ned_encode(1000, 1.0, 0.5, 0.0, 1.0, 0.0, 0.0),
        lambda m: m.highres_imu_encode(10**6, 0.1, 0, -9.8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 7, 0),
        lambda m: m.scaled_imu_encode(1000, 10, 0, -980, 0, 0, 0, 0, 0, 0),
        lambda m: m.distance_sensor_encode(1000, 10, 4000, 300, 0, 0, 0, 100),
        lambda m: m.global_position_int_encode(1000, -353632620, 1491652370, 584000, 0, 100, 0, 0, 0),
        lambda m: m.command_ack_encode(511, 0, 0, 0, 255, 191),
        lambda m: m.vfr_hud_encode(1.0, 1.0, 0, 50, 0.0, 0.0),
        lambda m: m.gps_global_origin_encode(-353632620, 1491652370, 584000, 0),
        lambda m: m.ekf_status_report_encode(0x3FF, 0.1, 0.1, 0.1, 0.1, 0.1),
        lambda m: m.follow_target_encode(
            1000, 3, -353632620, 1491652370, 584.0, [1, 0, 0], [0] * 3, [1, 0, 0, 0], [0] * 3, [0] * 3, 0
        ),
    ]
    return corpus_of(1, 1, vehicle) + corpus_of(2, 1, vehicle)


def gcs_corpus(vehicle: int = 1) -> list[bytes]:
    """What a ground station (255) sends: the SITL's input."""
    v = vehicle
    gcs: list[Encoder] = [
        lambda m: m.heartbeat_encode(6, 8, 0, 0, 4),
        lambda m: m.manual_control_encode(v, 0, 0, 500, 0, 0),
        lambda m: m.rc_channels_override_encode(v, 1, 1500, 1500, 1700, 1500, 0, 0, 0, 0),
        lambda m: m.command_long_encode(v, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),
        lambda m: m.command_long_encode(v, 1, 511, 0, 32, 10000, 0, 0, 0, 0, 0),
        lambda m: m.command_long_encode(v, 1, 176, 0, 1, 0, 0, 0, 0, 0, 0),
        lambda m: m.command_int_encode(v, 1, 0, 511, 0, 0, 32, 10000, 0, 0, 0, 0, 0),
        lambda m: m.set_mode_encode(v, 1, 0),
        lambda m: m.param_request_list_encode(v, 1),
        lambda m: m.param_request_read_encode(v, 1, b"SIM_MASS", -1),
        lambda m: m.param_set_encode(v, 1, b"SIM_DRAG", 0.3, 9),
        lambda m: m.mission_request_list_encode(v, 1, 0),
        lambda m: m.mission_count_encode(v, 1, 3, 0),
        lambda m: m.timesync_encode(0, 12345),
        lambda m: m.file_transfer_protocol_encode(0, v, 1, [0] * 251),
        lambda m: m.system_time_encode(0, 1000),
    ]
    return corpus_of(255, 190, gcs)
