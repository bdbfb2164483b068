"""Shared helpers of the consumer tests: Zenoh configs on loopback, the CLI as a subprocess, samples."""

from __future__ import annotations

import json
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from smlc_rover.consumers.columns import TELEMETRY_TO_COLUMN
from smlc_rover.telemetry import Telemetry
from smlc_rover.telemetry.schema import SCHEMA_VERSION
from smlc_rover.telemetry.zconfig import peer_config_dict

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "telemetry"))
from process_helpers import Cli  # noqa: E402
from telemetry_helpers import PREFIX, VEHICLE, free_endpoint, full_sample  # noqa: E402

__all__ = [
    "PREFIX",
    "VEHICLE",
    "Cli",
    "Publisher",
    "consumer_config_file",
    "free_endpoint",
    "full_sample",
    "samples_from_columns",
    "stamped",
    "wait_for",
    "zenoh_config_file",
]


def zenoh_config_file(path: Path, config: dict[str, Any]) -> Path:
    """`config` written to `path` as a Zenoh JSON5 file (JSON is valid JSON5)."""
    path.write_text(json.dumps(config))
    return path


def consumer_config_file(directory: Path, endpoint: str) -> Path:
    """A Zenoh JSON5 file for a consumer that connects to `endpoint` only (no listener, no scouting)."""
    return zenoh_config_file(directory / "consumer.json5", peer_config_dict(listen=(), connect=(endpoint,)))


def stamped(body: dict[str, Any], seq: int, vehicle: str = VEHICLE) -> dict[str, Any]:
    """`body` with the header a publisher adds (schema, seq, vehicle)."""
    return {"schema": SCHEMA_VERSION, "seq": seq, "vehicle": vehicle, **body}


def wait_for(condition: Callable[[], bool], timeout: float, poll: float = 0.01) -> bool:
    """Poll `condition` until it holds (True) or `timeout` s pass (False)."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(poll)
    return True


class Publisher:
    """Full samples every `period` s (about 500 Hz) from a background thread, from `start()` until
    `stop()` (or the end of the `with` block), numbered from step `first`. With `step_s`, a
    sample's `time` (the vehicle's clock) is step * step_s; otherwise full_sample's."""

    def __init__(
        self,
        telemetry: Telemetry,
        limit: int = 20_000,
        *,
        step_s: float | None = None,
        first: int = 0,
        period: float = 0.002,
    ) -> None:
        self.telemetry = telemetry
        self.step_s = step_s
        self.period = period
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(first, limit), daemon=True)

    def sample(self, step: int) -> dict[str, Any]:
        """The body published at `step`."""
        body = full_sample(step)
        return body if self.step_s is None else {**body, "time": step * self.step_s}

    def _run(self, first: int, limit: int) -> None:
        for step in range(first, first + limit):
            if self._stop.is_set():
                return
            self.telemetry.publish_sample(self.sample(step))
            time.sleep(self.period)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()

    def __enter__(self) -> Publisher:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.stop()


def samples_from_columns(cols: dict[str, np.ndarray]) -> list[dict[str, Any]]:
    """Sample bodies (no header) carrying a simulated run's columns: the plot mapping inverted."""
    samples = []
    for i in range(len(cols["t"])):
        sample: dict[str, Any] = {"state": "ACTIVE", "regime": "follow", "step_latency_us": 50.0}
        for field, column in TELEMETRY_TO_COLUMN.items():
            value = float(cols[column][i])
            sample[field] = None if value != value else value
        sample["saturated"] = bool(sample["saturated"])
        samples.append(sample)
    return samples
