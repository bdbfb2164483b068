"""The truth channel's payload is the JSON text json.dumps gives the record (the wire format
docs/telemetry.md documents), as bytes; the publisher puts it a burst at a time."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import pytest

import sitl.truth
from sitl.config import TruthConfig, load_config
from sitl.truth import TruthPublisher, truth_payload, truth_record
from sitl.world import Sample
from smlc_rover.settings import ConfigError


def _sample(accel: float = 0.25) -> Sample:
    return Sample(
        1.23, (1.5, 2.0, accel), (9.0, 2.1, -0.5), (1.5, 2.0, accel), (9.0, 2.1), 7.5, True, 0.4, False
    )


def test_payload_is_the_json_text_of_the_record() -> None:
    record = truth_record(7, "rover1", 101.23, _sample())
    assert truth_payload(record) == json.dumps(record, allow_nan=False).encode()
    assert json.loads(truth_payload(record)) == record


def test_payload_refuses_nan_as_json_dumps_does() -> None:
    record = truth_record(7, "rover1", 101.23, _sample(math.nan))
    with pytest.raises(ValueError):
        json.dumps(record, allow_nan=False)
    with pytest.raises(ValueError):
        truth_payload(record)


class _Recorder:
    """A Zenoh session and publisher stand-in that keeps what is put."""

    def __init__(self) -> None:
        self.puts: list[bytes] = []
        self.closed = False

    def declare_publisher(self, key: str, **options: object) -> _Recorder:
        return self

    def put(self, payload: bytes) -> None:
        self.puts.append(payload)

    def undeclare(self) -> None:
        pass

    def close(self) -> None:
        self.closed = True


@pytest.mark.parametrize("burst", [1, 10])
def test_records_are_put_a_burst_at_a_time_and_the_rest_on_close(monkeypatch, burst: int) -> None:
    recorder = _Recorder()
    monkeypatch.setattr(sitl.truth.zenoh, "open", lambda config: recorder)
    publisher = TruthPublisher(TruthConfig(enabled=True, period=0.01, burst=burst))
    for k in range(25):
        publisher.publish(k * 0.01, replace(_sample(), t=k * 0.01))
        assert len(recorder.puts) == (k + 1) // burst * burst  # nothing put before its burst is full
    publisher.close()
    records = [json.loads(p) for p in recorder.puts]
    assert [r["seq"] for r in records] == list(range(25)) and recorder.closed
    assert [r["time"] for r in records] == [k * 0.01 for k in range(25)]


def test_burst_is_checked() -> None:
    with pytest.raises(ConfigError, match="truth.burst"):
        load_config(None, ["truth.burst=0"])
