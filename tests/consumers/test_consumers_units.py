"""The consumers' small pure pieces: loss counting, sparklines, history pace, signals, schemas."""

from __future__ import annotations

import json
import os
import signal

from consumer_helpers import full_sample, stamped

from smlc_rover.consumers.dashboard import HISTORY_STEP_S, VehicleView, describe_event
from smlc_rover.consumers.loss import SeqCounter
from smlc_rover.consumers.schemas import event_json_schema
from smlc_rover.consumers.signals import stop_on_signals
from smlc_rover.consumers.sparkline import BARS, sparkline
from smlc_rover.telemetry.schema import EVENT_FIELDS, EVENT_KIND_FIELDS


def test_seq_counter_counts_gaps_and_restarts():
    counter = SeqCounter()
    gaps = [counter.observe(seq) for seq in (10, 11, 14, 15, 0, 1, 3)]
    assert gaps == [0, 0, 2, 0, 0, 0, 1]  # a consumer joining at seq 10 has missed nothing
    assert (counter.received, counter.missed, counter.restarts, counter.last) == (7, 3, 1, 3)


def test_sparkline_scales_to_its_range_and_leaves_gaps():
    assert sparkline([0, 1, 2, 3, 4, 5, 6, 7], 8) == BARS
    assert sparkline([5, None, 5, float("nan")], 4) == f"{BARS[3]} {BARS[3]} "
    assert sparkline(range(100), 10) == sparkline(range(90, 100), 10)
    assert sparkline([None, None], 5) == "  "


def test_history_keeps_one_point_per_step_of_vehicle_time():
    view = VehicleView("r1")
    samples = [stamped(full_sample(i) | {"time": i * 0.01}, i, "r1") for i in range(300)]
    view.add_samples(samples, received_ns=1)
    assert len(view.history["gap"]) == round(3.0 / HISTORY_STEP_S)
    view.add_samples([stamped(full_sample() | {"time": 0.0}, 0, "r1")], received_ns=2)  # restart
    assert len(view.history["gap"]) == round(3.0 / HISTORY_STEP_S) + 1


def test_stop_on_signals_sets_the_event_and_restores_the_handlers():
    before = signal.getsignal(signal.SIGTERM)
    with stop_on_signals() as stop:
        os.kill(os.getpid(), signal.SIGTERM)
        assert stop.wait(2.0)
    assert signal.getsignal(signal.SIGTERM) is before


def test_event_schema_requires_the_common_fields_only():
    schema = event_json_schema()
    json.dumps(schema)
    assert schema["required"] == [f.name for f in EVENT_FIELDS]
    kind_fields = {f.name for fields in EVENT_KIND_FIELDS.values() for f in fields}
    assert set(schema["properties"]) == {f.name for f in EVENT_FIELDS} | kind_fields
    assert schema["properties"]["reason"]["description"].startswith("(transition) ")


def test_events_read_as_one_line():
    start = {"kind": "transition", "from_state": None, "to_state": "WAITING", "reason": "started"}
    assert describe_event(start) == "start -> WAITING: started"
    assert describe_event({"kind": "log", "level": "error", "message": "x"}) == "error: x"


def test_sparkline_survives_the_extremes_of_double_precision():
    line = sparkline([-1.7e308, 0.0, 1.7e308, float("inf"), None], 5)
    assert line == BARS[0] + BARS[len(BARS) // 2] + BARS[-1] + "  "
