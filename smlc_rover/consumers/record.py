"""`smlc-rover record`: Zenoh telemetry into an MCAP file, one JSON-schema channel per key expression.

Channels are named by the key expression the payloads arrive on
(`{prefix}/{vehicle}/v1/telemetry` and `.../event`, and `.../truth` when a simulator
publishes its true state), with JSON messages
(`json`) and JSON-schema schemas (`jsonschema`), as Foxglove and PlotJuggler read
them. Log and publish times are the receive time (Unix ns); the MCAP sequence is
the payload's `seq`. A final metadata record `smlc-rover.recording` holds the
counts the command prints.
"""

from __future__ import annotations

import threading
from collections import defaultdict
from pathlib import Path
from typing import Any, BinaryIO

from mcap.writer import Writer

from smlc_rover import __version__
from smlc_rover.consumers.feed import Batch, LiveFeed, pump
from smlc_rover.consumers.loss import SeqCounter
from smlc_rover.consumers.schemas import (
    EVENT_SCHEMA_NAME,
    MESSAGE_ENCODING,
    SAMPLE_SCHEMA_NAME,
    SCHEMA_ENCODING,
    TRUTH_SCHEMA_NAME,
    event_json_schema,
    schema_bytes,
    truth_json_schema,
)
from smlc_rover.consumers.truth_score import TruthScore
from smlc_rover.telemetry.keys import VehicleKeys
from smlc_rover.telemetry.schema import SCHEMA_VERSION, encode, json_schema

CHUNK_SIZE = 256 * 1024  # a smaller chunk than the default bounds what a power cut can take
METADATA_NAME = "smlc-rover.recording"
_SAMPLE, _EVENT, _TRUTH = "telemetry", "event", "truth"


class McapRecorder:
    """Writes decoded telemetry samples and events to an MCAP file as they come."""

    def __init__(self, out: str | Path, prefix: str) -> None:
        """Create `out` (overwriting it) and write the header and both schemas."""
        self.path = Path(out)
        self.prefix = prefix
        self._file: BinaryIO = self.path.open("wb")
        self._writer = Writer(self._file, chunk_size=CHUNK_SIZE)
        self._writer.start(profile="", library=f"smlc-rover {__version__}")
        self._schema_ids = {
            _SAMPLE: self._writer.register_schema(
                SAMPLE_SCHEMA_NAME, SCHEMA_ENCODING, schema_bytes(json_schema())
            ),
            _EVENT: self._writer.register_schema(
                EVENT_SCHEMA_NAME, SCHEMA_ENCODING, schema_bytes(event_json_schema())
            ),
            _TRUTH: self._writer.register_schema(
                TRUTH_SCHEMA_NAME, SCHEMA_ENCODING, schema_bytes(truth_json_schema())
            ),
        }
        self._channels: dict[str, int] = {}
        self.counts: dict[str, SeqCounter] = defaultdict(SeqCounter)
        self.lost: dict[str, int] = defaultdict(int)  # by topic: lost in transit, per zenoh-ext
        self._last_ns = 0
        self._closed = False

    def write(self, batch: Batch) -> None:
        """Append every sample, event and truth record of `batch`, stamped with its receive time."""
        log_time = max(batch.received_ns, self._last_ns)  # MCAP readers expect time order
        self._last_ns = log_time
        for kind, items in ((_SAMPLE, batch.samples), (_EVENT, batch.events), (_TRUTH, batch.truth)):
            for item in items:
                self._write(kind, item, log_time)
        for vehicle, stream, count in batch.misses:
            self.lost[f"{VehicleKeys(self.prefix, vehicle).base}/{stream}"] += count

    def _write(self, kind: str, item: dict[str, Any], log_time: int) -> None:
        """One message on the channel of `item`'s vehicle and `kind`."""
        topic = f"{VehicleKeys(self.prefix, item['vehicle']).base}/{kind}"
        self.counts[topic].observe(item["seq"])
        self._writer.add_message(
            self._channel(topic, kind, item["vehicle"]),
            log_time=log_time,
            data=encode(item),
            publish_time=log_time,
            sequence=item["seq"] & 0xFFFFFFFF,
        )

    def _channel(self, topic: str, kind: str, vehicle: str) -> int:
        """The channel id of `topic`, registered the first time it is seen."""
        if topic not in self._channels:
            self._channels[topic] = self._writer.register_channel(
                topic,
                MESSAGE_ENCODING,
                self._schema_ids[kind],
                metadata={"vehicle": vehicle, "schema_version": SCHEMA_VERSION},
            )
        return self._channels[topic]

    def totals(self, kind: str = _SAMPLE) -> tuple[int, int]:
        """(written, missed) over every channel of `kind` (samples by default)."""
        picked = [c for topic, c in self.counts.items() if topic.endswith(f"/{kind}")]
        return sum(c.received for c in picked), sum(c.missed for c in picked)

    def close(self, refused: int = 0) -> None:
        """Write the counts as metadata, then the summary and footer, and close the file."""
        if self._closed:
            return
        self._closed = True
        summary = {"refused": str(refused)}
        for topic, c in self.counts.items():
            summary.update(
                {
                    f"{topic}:written": str(c.received),
                    f"{topic}:missed": str(c.missed),
                    f"{topic}:restarts": str(c.restarts),
                    f"{topic}:lost_in_transit": str(self.lost.get(topic, 0)),
                }
            )
        try:
            self._writer.add_metadata(METADATA_NAME, summary)
            self._writer.finish()
        finally:
            self._file.close()


def record(
    feed: LiveFeed,
    recorder: McapRecorder,
    stop: threading.Event,
    duration: float | None = None,
    score: TruthScore | None = None,
) -> None:
    """Record `feed` until `stop` is set or `duration` s pass, judging it by the truth on the
    way (`score`); the file is closed in every case."""

    def consume(batch: Batch) -> None:
        recorder.write(batch)
        if score is not None:
            score.add(batch)

    try:
        pump(feed, consume, stop, duration)
    finally:
        recorder.close(feed.refused)


def summary_lines(recorder: McapRecorder, refused: int, score: TruthScore | None = None) -> list[str]:
    """The report of a recording: per channel, the spacing error against the truth where a
    simulator published it (`score`), then the totals."""
    lines = [
        f"  {topic}: {c.received} written, {c.missed} missed (seq gaps)"
        + (f", {recorder.lost[topic]} lost in transit" if recorder.lost.get(topic) else "")
        + (f", {c.restarts} restarts" if c.restarts else "")
        for topic, c in sorted(recorder.counts.items())
    ]
    if score is not None:
        lines += [verdict.line() for verdict in score.verdicts()]
        lines += [
            f"  {vehicle}: truth recorded, no true error: {why}" for vehicle, why in score.problems.items()
        ]
    written, missed = recorder.totals()
    events, _ = recorder.totals(_EVENT)
    lines.append(
        f"wrote {written} samples and {events} events to {recorder.path}; "
        f"{missed} samples dropped before they reached the recorder (seq gaps); "
        f"{refused} payloads refused"
    )
    return lines
