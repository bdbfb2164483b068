"""`smlc-rover fuzz`: hostile frames at the service and at the SITL, on loopback, with a verdict.

The service part plays the vehicle from the address the service pins (so every frame is
parsed and decoded, not dropped as a stranger's): heartbeats and state at 100 Hz that
make the service ACTIVE, and between them, one second in two, random, mutated and
replayed frames (a replay fails it safe; the quiet second lets it recover). Every
MANUAL_CONTROL the service sends back is checked against the configured limits
(|z| <= 1000, or the release value; never reverse if cruise.allow_reverse is false).
The SITL part is its ground station (the peer its link pins) and throws the same kinds
of frames built from ground-station messages; its world must stay finite and its
throttle within [-1, 1]. A crash is a service loop or SITL thread that ended.
"""

from __future__ import annotations

import math
import random
import select
import socket
import threading
from dataclasses import dataclass, field
from typing import Any

from pymavlink import mavutil

from smlc_rover.mavlink.untyped import Codec
from smlc_rover.rig.fuzz_frames import FrameMaker, gcs_corpus, vehicle_corpus

mavlink = mavutil.mavlink
INT16_MAX = 2**15 - 1
BATCH = 50
"""Hostile frames between two state periods (and between two reads of the replies)."""
PERIOD = 0.01
HOSTILE, QUIET = 100, 100
"""Periods of each cycle with and without hostile frames: a replay fails the service safe,
the quiet ones let it recover, so that its throttle is checked in ACTIVE too."""


@dataclass
class PartResult:
    """What one target went through."""

    frames: int = 0
    kinds: dict[str, int] = field(default_factory=dict)
    crashes: int = 0
    throttle_commands: int = 0
    out_of_limits: int = 0
    notes: list[str] = field(default_factory=list)
    counters: dict[str, Any] = field(default_factory=dict)


def _udp() -> socket.socket:
    """A non-blocking UDP socket on a loopback port the OS picks."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    return sock


def _drain(sock: socket.socket, parser: Codec, timeout: float) -> list[Any]:
    """Messages that arrived on `sock` within `timeout` s."""
    out: list[Any] = []
    ready, _, _ = select.select([sock], [], [], timeout)
    while ready:
        try:
            data = sock.recv(65535)
        except BlockingIOError:
            break
        try:
            out.extend(parser.parse_buffer(data) or [])
        except Exception:  # a reply we cannot parse is not the target's fault
            parser.buf, parser.buf_index = bytearray(), 0
    return out


def throttle_ok(z: int, allow_reverse: bool) -> bool:
    """A MANUAL_CONTROL throttle within the configured limits (or the release value)."""
    return z == INT16_MAX or (-1000 <= z <= 1000 and (allow_reverse or z >= 0))


def fuzz_service(frames: int, seed: int) -> PartResult:
    """`frames` hostile frames at a running service from its vehicle's own address."""
    from smlc_rover.service.config import load_service_config
    from smlc_rover.service.loop import ControlService

    result = PartResult()
    config = load_service_config(None, ['mavlink.endpoint="udpin:127.0.0.1:0"', "telemetry.enabled=false"])
    service = ControlService(config)
    thread = threading.Thread(target=service.run, name="fuzzed-service", daemon=True)
    thread.start()
    if not service.started.wait(10) or service.link is None or service.link.local_address is None:
        result.crashes, result.notes = 1, ["the service did not start"]
        return result
    target = ("127.0.0.1", service.link.local_address[1])
    sock, rng = _udp(), random.Random(seed)
    maker = FrameMaker(rng, vehicle_corpus())
    vehicle, lead = mavlink.MAVLink(None, 1, 1), mavlink.MAVLink(None, 2, 1)
    replies = mavlink.MAVLink(None, 254, 1)
    replies.robust_parsing = True
    k = 0
    try:
        while result.frames < frames and thread.is_alive():
            ms = k * 10
            state = [
                (lead, lead.local_position_ned_encode(ms, 3.0 + 0.01 * k, 0, 0, 1, 0, 0)),
                (vehicle, vehicle.attitude_encode(ms, 0, 0, 0, 0, 0, 0)),
                (vehicle, vehicle.local_position_ned_encode(ms, 0.01 * k, 0, 0, 1, 0, 0)),
            ]
            if k % 20 == 0:  # armed, MANUAL
                state.insert(0, (vehicle, vehicle.heartbeat_encode(10, 3, 0xC1, 0, 4)))
            for encoder, msg in state:
                frame = bytes(msg.pack(encoder))
                encoder.seq = (encoder.seq + 1) % 256
                maker.remember(frame)
                sock.sendto(frame, target)
            if k % (HOSTILE + QUIET) < HOSTILE:
                for _ in range(BATCH):
                    sock.sendto(maker.next(), target)
                result.frames += BATCH
            for msg in _drain(sock, replies, PERIOD):
                if msg.get_type() == "MANUAL_CONTROL":
                    result.throttle_commands += 1
                    if not throttle_ok(msg.z, config.cruise.allow_reverse):
                        result.out_of_limits += 1
                        result.notes.append(f"throttle z={msg.z} outside the limits")
            k += 1
    finally:
        alive = thread.is_alive()
        service.stop()
        thread.join(timeout=5)
        sock.close()
    result.kinds = dict(maker.kinds)
    result.crashes += 0 if alive else 1
    counters = service.counters
    result.counters = {
        "entered_active": counters["entered_active"],
        "entered_failsafe": counters["entered_failsafe"],
        "steps": counters["steps"],
        "bad_data": service.link.counters.bad_data,
        "invalid_samples": service.link.counters.invalid_samples,
    }
    if not counters["entered_active"]:
        result.notes.append("the service never became ACTIVE (its throttle was not exercised)")
    return result


def fuzz_sitl(frames: int, seed: int) -> PartResult:
    """`frames` hostile frames at a running SITL endpoint from its ground station's address."""
    from sitl.background import run_in_thread
    from sitl.config import load_config
    from sitl.endpoint import Endpoint

    result = PartResult()
    endpoint = Endpoint(load_config(None, ['link.mavlink=["udpin:127.0.0.1:0"]']))
    thread, errors = run_in_thread(endpoint, "fuzzed-sitl")  # a crash is what it counts
    target = ("127.0.0.1", endpoint.links[0].local_port)
    sock, rng = _udp(), random.Random(seed + 1)
    maker = FrameMaker(rng, gcs_corpus())
    gcs, replies = mavlink.MAVLink(None, 255, 190), mavlink.MAVLink(None, 254, 1)
    replies.robust_parsing = True
    hello = [
        gcs.heartbeat_encode(6, 8, 0, 0, 4),
        gcs.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),  # arm
        gcs.manual_control_encode(1, 0, 0, 300, 0, 0),
    ]
    try:
        while result.frames < frames and thread.is_alive():
            for msg in hello:
                frame = bytes(msg.pack(gcs))
                maker.remember(frame)
                sock.sendto(frame, target)
            for _ in range(BATCH):
                sock.sendto(maker.next(), target)
            result.frames += BATCH
            _drain(sock, replies, PERIOD)
            sample, override = endpoint.world.sample, endpoint.autopilot.override
            result.throttle_commands += 1
            if not (
                -1.0 <= sample.throttle <= 1.0
                and (override is None or -1 <= override <= 1)
                and all(map(math.isfinite, sample.ego))
            ):
                result.out_of_limits += 1
                result.notes.append(f"SITL throttle {sample.throttle}, override {override}, ego {sample.ego}")
    finally:
        alive = thread.is_alive()
        endpoint.stop()
        thread.join(timeout=5)
        endpoint.close()
        sock.close()
    result.kinds = dict(maker.kinds)
    result.crashes = 0 if alive and not errors else 1
    result.notes += [f"SITL raised {exc!r}" for exc in errors]
    result.counters = {
        "t": endpoint.t,
        "bad_input": endpoint.counters.bad_total(),
        "strangers": endpoint.links[0].strangers_total,
    }
    return result


def run_fuzz(frames: int, seed: int) -> dict[str, Any]:
    """Both parts, half the frames each; the summary `smlc-rover fuzz` prints."""
    parts = {"service": fuzz_service(frames - frames // 2, seed), "sitl": fuzz_sitl(frames // 2, seed)}
    summary: dict[str, Any] = {name: vars(part) for name, part in parts.items()}
    summary["frames"] = sum(p.frames for p in parts.values())
    summary["crashes"] = sum(p.crashes for p in parts.values())
    summary["out_of_limits"] = sum(p.out_of_limits for p in parts.values())
    summary["ok"] = (
        summary["crashes"] == 0
        and summary["out_of_limits"] == 0
        and all(p.throttle_commands > 0 for p in parts.values())
    )
    return summary
