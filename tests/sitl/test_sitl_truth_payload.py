"""The truth channel's payload is the JSON text json.dumps gives the record (the wire format
docs/telemetry.md documents), as bytes."""

from __future__ import annotations

import json
import math

import pytest

from sitl.truth import truth_payload, truth_record
from sitl.world import Sample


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
