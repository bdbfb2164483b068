"""ArduPilot's side of the SITL JSON protocol, as libraries/SITL/SIM_JSON.cpp plays it, for tests.

The peer sends binary servo frames and reads the replies the way ArduPilot does: the
bytes go into a buffer, every '\\n' becomes NUL, and the text between the last two NULs
is parsed by an emulation of parse_sensors in the releases that locate keys with strstr
and read vectors with sscanf("[%f, %f, %f]") (strict about spaces), and again by a
strict JSON parser without NaN or Infinity (what the newest releases accept).
"""

from __future__ import annotations

import json
import re
import socket
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import pytest

import sitl  # noqa: F401  (selects MAVLink 2: must come before pymavlink)

# isort: split
from sitl.ardupilot_json import ServoFrame, encode_servo
from sitl.config import load_config
from sitl.json_backend import JsonBackend

NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
"""What strtod/%f accept, finite values only."""
_SCALAR = re.compile(rf"\s*({NUMBER})")
_VECTORS = {n: re.compile(r"\[" + r",\s*".join([rf"\s*({NUMBER})"] * n)) for n in (3, 4)}
"""sscanf("[%f, %f, %f]"): '[' must come first; each ',' right after its number."""

KEYTABLE = (
    ("", "timestamp", 1, True),
    ("imu", "gyro", 3, True),
    ("imu", "accel_body", 3, True),
    ("", "position", 3, True),
    ("", "attitude", 3, False),
    ("", "quaternion", 4, False),
    ("", "velocity", 3, True),
    ("", "rng_1", 1, False),
    ("rc", "rc_1", 1, False),
    ("rc", "rc_3", 1, False),
)
"""(section, key, values, required) as in SIM_JSON.h's keytable."""


def parse_sensors(line: str) -> dict[str, Any]:
    """Fields of one state line as SIM_JSON.cpp's strstr parser reads them; AssertionError if not."""
    fields: dict[str, Any] = {}
    for section, key, count, required in KEYTABLE:
        p = line.find(section)
        q = line.find(key, p + len(section) + 1) if p >= 0 else -1
        if q < 0:
            assert not required, f"required {section}/{key} missing in {line!r}"
            continue
        value = line[q + len(key) + 2 :]
        pattern = _SCALAR if count == 1 else _VECTORS[count]
        match = pattern.match(value)
        assert match, f"{section}/{key}: ArduPilot cannot parse {value[:40]!r}"
        numbers = [float(g) for g in match.groups()]
        fields[key] = numbers[0] if count == 1 else numbers
    assert "attitude" in fields or "quaternion" in fields, "neither attitude nor quaternion"
    return fields


def _no_constant(name: str) -> None:
    raise AssertionError(f"{name} is not JSON")


def check_strict_json(line: str) -> dict[str, Any]:
    """The line as strict JSON (no NaN/Infinity), compact (no whitespace)."""
    assert not re.search(r"\s", line), f"whitespace in {line!r}"
    return json.loads(line, parse_constant=_no_constant)


@dataclass
class SensorBuffer:
    """SIM_JSON.cpp's sensor_buffer: '\\n' to NUL, the text between the last two NULs is a state."""

    data: bytearray = field(default_factory=bytearray)

    def feed(self, datagram: bytes) -> str | None:
        """Add a datagram; the newest complete state, or None (ArduPilot parses nothing yet)."""
        self.data += datagram.replace(b"\n", b"\0")
        end = self.data.rfind(b"\0")
        if end <= 0:
            return None
        start = self.data.rfind(b"\0", 0, end)
        if start < 0:
            return None
        line = bytes(self.data[start + 1 : end]).decode("ascii")
        del self.data[:end]
        return line


@dataclass
class Reply:
    """One reply: the raw datagram and its fields as ArduPilot parses them."""

    raw: bytes
    fields: dict[str, Any]

    def __getitem__(self, key: str) -> Any:
        return self.fields[key]


class ArduPilotPeer:
    """A UDP peer on 127.0.0.1 that sends servo frames to the backend and parses its replies."""

    def __init__(self, port: int, rate: int = 400, channels: int = 16) -> None:
        self.target = ("127.0.0.1", port)
        self.rate, self.channels = rate, channels
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.buffer = SensorBuffer()

    def frame(
        self,
        count: int,
        pwm: dict[int, int] | None = None,
        rate: int | None = None,
        channels: int | None = None,
    ) -> bytes:
        """A servo frame: channels 1-4 at 1500 us, the rest 0 (not driven), `pwm` on top."""
        values = [1500] * 4 + [0] * ((channels or self.channels) - 4)
        for channel, value in (pwm or {}).items():
            values[channel - 1] = value
        return encode_servo(ServoFrame(rate or self.rate, count, tuple(values)))

    def send_raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.target)

    def receive(self, timeout: float = 2.0) -> Reply:
        """The next reply, checked the way ArduPilot reads it."""
        self.sock.settimeout(timeout)
        raw, _ = self.sock.recvfrom(65536)
        assert raw.startswith(b"\n") and raw.endswith(b"\n"), f"not '\\n'-framed: {raw!r}"
        line = self.buffer.feed(raw)
        assert line is not None, "ArduPilot would not find a complete state in the buffer"
        fields = parse_sensors(line)
        assert check_strict_json(line)["timestamp"] == fields["timestamp"]
        return Reply(raw, fields)

    def silent(self, timeout: float = 0.1) -> bool:
        """True if no datagram arrives within `timeout`."""
        self.sock.settimeout(timeout)
        try:
            self.sock.recvfrom(65536)
        except TimeoutError:
            return True
        return False

    def exchange(self, count: int, pwm: dict[int, int] | None = None, **kw: Any) -> Reply:
        """Send one frame and return its reply."""
        self.send_raw(self.frame(count, pwm, **kw))
        return self.receive()

    def drive(self, counts: range, pwm: dict[int, int] | None = None) -> list[Reply]:
        """One frame per count at the frame rate (as ArduPilot paces them), one reply each."""
        replies = []
        start = time.monotonic()
        for i, count in enumerate(counts):
            delay = start + i / self.rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            replies.append(self.exchange(count, pwm))
        return replies

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def start_json() -> Iterator[Callable[..., JsonBackend]]:
    """start_json("key=value", ...): a backend on a free loopback port, scenario started at once."""
    started: list[tuple[JsonBackend, threading.Thread]] = []

    def start(*overrides: str) -> JsonBackend:
        config = load_config(
            None,
            [
                "ardupilot.enabled=true",
                "ardupilot.port=0",
                "ardupilot.lead_links=[]",
                'ardupilot.start="immediately"',
                *overrides,
            ],
        )
        backend = JsonBackend(config)
        thread = threading.Thread(target=backend.run, daemon=True)
        thread.start()
        started.append((backend, thread))
        return backend

    yield start
    for backend, thread in started:
        backend.stop()
        thread.join(5)
        backend.close()
