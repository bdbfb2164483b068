"""The state and text of `smlc-rover watch`: per-vehicle latest values, history, rate and loss.

Pure: it is fed batches and the current time and returns text; the watch loop
decides where the text goes (a redrawn screen or plain lines).
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from smlc_rover.consumers.feed import Batch
from smlc_rover.consumers.loss import SeqCounter
from smlc_rover.consumers.sparkline import sparkline
from smlc_rover.telemetry.subscriber import SAMPLES

HISTORY = 40
HISTORY_STEP_S = 0.25  # one sparkline point per 0.25 s of vehicle time: 10 s of history
RATE_WINDOW_S = 2.0  # the rate is counted over the last 2 s of the vehicle's clock
RATE_MIN_SPAN_S = 0.25  # ... once its samples span this much of it
RATE_WINDOW_NS = 2_000_000_000  # samples received longer ago than this do not count (stopped: 0/s)
RATE_MAX_SAMPLES = 100_000  # bound of the samples kept for the rate (a very fast stream)
SETTLE_NS = 250_000_000  # a joining consumer's cache burst is over this long after it began
NOTICES = 6


@dataclass(frozen=True, slots=True)
class Row:
    """One displayed signal: label, sample field, number format and unit."""

    label: str
    field: str
    spec: str
    unit: str = ""


ROWS = (
    Row("gap", "gap", ".3f", "m"),
    Row("e", "e", "+.4f"),  # m in follow, m/s in cruise: the unit comes from the regime
    Row("speed", "ego_speed", ".3f", "m/s"),
    Row("throttle", "throttle", "+.3f"),
    Row("u_c", "u_c", "+.3f", "N"),
    Row("u_n", "u_n", "+.3f", "N"),
    Row("k", "k", ".3f"),
    Row("alpha", "alpha", ".3f"),
    Row("q", "q", ".3f"),
)

_RESET = "\x1b[0m"
_STATE_COLOURS = {"ACTIVE": "\x1b[32m", "STANDBY": "\x1b[33m", "FAILSAFE": "\x1b[1;31m", "WAITING": "\x1b[2m"}
_OFFLINE = "\x1b[31m"
_BOLD = "\x1b[1m"


def fmt(value: Any, spec: str) -> str:
    """`value` formatted with `spec`, or '-' when it is missing."""
    return "-" if value is None else format(value, spec)


def u_n_share(sample: dict[str, Any]) -> float | None:
    """The network's share |u_n| / (|u_c| + |u_n|) of the control effort, None when unknown."""
    u_c, u_n = sample.get("u_c"), sample.get("u_n")
    if u_c is None or u_n is None or abs(u_c) + abs(u_n) == 0:
        return None
    return abs(u_n) / (abs(u_c) + abs(u_n))


def describe_event(event: dict[str, Any]) -> str:
    """An event as one line of text."""
    if event["kind"] == "transition":
        return f"{event['from_state'] or 'start'} -> {event['to_state']}: {event['reason']}"
    return f"{event['level']}: {event['message']}"


@dataclass
class VehicleView:
    """What the dashboard knows of one vehicle."""

    vehicle: str
    alive: bool = False
    last: dict[str, Any] | None = None
    last_event: str | None = None
    seq: SeqCounter = field(default_factory=SeqCounter)
    history: dict[str, deque[float | None]] = field(
        default_factory=lambda: {row.field: deque(maxlen=HISTORY) for row in ROWS}
    )
    latencies: deque[float] = field(default_factory=lambda: deque(maxlen=HISTORY))
    recent: deque[tuple[int, float]] = field(  # (received_ns, vehicle time) of this run's samples
        default_factory=lambda: deque(maxlen=RATE_MAX_SAMPLES)
    )
    history_time: float | None = None
    first_ns: int | None = None  # when its first samples arrived (a joiner: the cache's burst)
    last_ns: int | None = None  # when its latest samples arrived
    lost: int = 0

    def add_samples(self, samples: list[dict[str, Any]], received_ns: int) -> bool:
        """Take in this vehicle's samples of one batch; True if a new run began in it."""
        restarts = self.seq.restarts
        for sample in samples:
            seen = self.seq.restarts
            self.seq.observe(sample["seq"])
            t = sample.get("time")
            if self.seq.restarts > seen or (t is not None and self.recent and t < self.recent[-1][1]):
                self.recent.clear()  # a new run (or the vehicle's clock went back): count anew
            if t is not None:
                self.recent.append((received_ns, t))
            if self._history_due(t):
                for name, values in self.history.items():
                    values.append(sample.get(name))
            if sample.get("step_latency_us") is not None:
                self.latencies.append(sample["step_latency_us"])
        self.last = samples[-1]
        if self.first_ns is None:
            self.first_ns = received_ns
        self.last_ns = received_ns
        return self.seq.restarts > restarts

    def _history_due(self, t: float | None) -> bool:
        """Whether a sample at vehicle time `t` adds a sparkline point (every HISTORY_STEP_S, and
        after time went back, i.e. a restart)."""
        due = (
            t is None
            or self.history_time is None
            or t < self.history_time
            or t >= self.history_time + HISTORY_STEP_S
        )
        if due:
            self.history_time = t
        return due

    def rate(self, now_ns: int) -> float | None:
        """Samples received per second of the vehicle's clock (their `time`), None until known.

        Counted over the samples of the current run received in the last RATE_WINDOW_NS
        and, of those, stamped within the last RATE_WINDOW_S of vehicle time: (n - 1)
        samples over the vehicle time between the first and the last. Arrival times do
        not enter it, so the history a consumer joins with (the service's cache, in a
        burst over one or several batches), a recovery from the cache after a link drop,
        or a network stall do not change it: a vehicle that publishes at 100 Hz shows
        100/s. It is unknown (None) until the samples span RATE_MIN_SPAN_S of vehicle
        time, and 0 once none has arrived for RATE_WINDOW_NS (the vehicle stopped).
        """
        while self.recent and self.recent[0][0] < now_ns - RATE_WINDOW_NS:
            self.recent.popleft()
        if not self.recent:
            return None if self.last is None else 0.0
        newest = self.recent[-1][1]
        times = [t for _, t in self.recent if t >= newest - RATE_WINDOW_S]
        span = newest - times[0]
        return (len(times) - 1) / span if span >= RATE_MIN_SPAN_S else None

    def settled(self, now_ns: int) -> bool:
        """Whether its samples have kept arriving for SETTLE_NS since the first ones: what a
        consumer joins with (the cache, in one burst over a few batches) is in, so the latest
        sample is the vehicle's current state."""
        return (
            self.first_ns is not None
            and self.last_ns is not None
            and self.last_ns > self.first_ns
            and now_ns - self.first_ns >= SETTLE_NS
        )

    def error_unit(self) -> str:
        """The unit of e: m when following, m/s in cruise."""
        return "m/s" if self.last and self.last.get("regime") == "cruise" else "m"


class Dashboard:
    """Every vehicle seen (in samples or liveliness), and the recent notices."""

    def __init__(self, scope: str) -> None:
        """`scope` names what is watched, e.g. `smlc/*/v1`."""
        self.scope = scope
        self.views: dict[str, VehicleView] = {}
        self.notices: deque[str] = deque(maxlen=NOTICES)
        self.samples = 0

    def view(self, vehicle: str) -> VehicleView:
        """The view of `vehicle`, created the first time it is seen."""
        if vehicle not in self.views:
            self.views[vehicle] = VehicleView(vehicle)
        return self.views[vehicle]

    def notice(self, text: str) -> str:
        """Keep `text` among the recent notices and return it."""
        self.notices.append(text)
        return text

    def update(self, batch: Batch) -> list[str]:
        """Take in a batch; return the notices it caused (vehicles coming and going, events)."""
        notices = [
            self.notice(f"{vehicle} {'online' if online else 'offline'}")
            for vehicle, online in self._liveliness(batch.alive)
        ]
        by_vehicle: dict[str, list[dict[str, Any]]] = {}
        for sample in batch.samples:
            by_vehicle.setdefault(sample["vehicle"], []).append(sample)
        for vehicle, samples in by_vehicle.items():
            if self.view(vehicle).add_samples(samples, batch.received_ns):
                notices.append(self.notice(f"{vehicle} new run (seq went back)"))
        self.samples += len(batch.samples)
        for vehicle, stream, count in batch.misses:
            what = "samples" if stream == SAMPLES else "events"
            if stream == SAMPLES:
                self.view(vehicle).lost += count
            notices.append(self.notice(f"{vehicle} lost {count} {what} in transit"))
        for event in batch.events:
            text = describe_event(event)
            self.view(event["vehicle"]).last_event = text
            notices.append(self.notice(f"{event['vehicle']} {text}"))
        return notices

    def rates_known(self, now_ns: int) -> bool:
        """Whether every vehicle that sent samples has a known rate."""
        return all(view.rate(now_ns) is not None for view in self.views.values() if view.last)

    def current(self, now_ns: int) -> bool:
        """Whether every vehicle that sent samples has a known rate and is past the burst it
        joined with (what `watch --once` waits for)."""
        return all(
            view.rate(now_ns) is not None and view.settled(now_ns)
            for view in self.views.values()
            if view.last
        )

    def _liveliness(self, alive: frozenset[str]) -> Iterable[tuple[str, bool]]:
        """The (vehicle, online) changes that `alive` brings."""
        for vehicle in sorted(alive | set(self.views)):
            view = self.view(vehicle)
            online = vehicle in alive
            if online != view.alive:
                view.alive = online
                yield vehicle, online

    def plain_lines(self, now_ns: int) -> list[str]:
        """One `key=value` line per vehicle that has sent samples."""
        return [_plain_line(view, now_ns) for _, view in sorted(self.views.items()) if view.last]

    def screen(self, now_ns: int, width: int = HISTORY) -> str:
        """The full-screen view: a block per vehicle, then the recent notices."""
        clock = time.strftime("%H:%M:%S", time.localtime(now_ns / 1e9))
        lines = [
            f"{_BOLD}smlc-rover watch{_RESET}  {self.scope}  {len(self.views)} vehicle(s)  "
            f"{clock}  (Ctrl-C quits)",
            "",
        ]
        if not self.views:
            lines.append("waiting for telemetry ...")
        for _, view in sorted(self.views.items()):
            lines += _screen_block(view, now_ns, width)
        if self.notices:
            lines += ["recent:", *(f"  {n}" for n in self.notices)]
        return "\n".join(lines)


def _status(view: VehicleView, now_ns: int) -> dict[str, str]:
    """The header values of a vehicle, as text."""
    last = view.last or {}
    latency = fmt(last.get("step_latency_us"), ".0f")
    worst = fmt(max(view.latencies, default=None), ".0f")
    return {
        "state": last.get("state", "-"),
        "regime": last.get("regime", "-"),
        "t": fmt(last.get("time"), ".3f"),
        "rate": fmt(view.rate(now_ns), ".1f"),
        "latency_us": latency,
        "latency_max_us": worst,
        "missed": str(view.seq.missed),
        "lost": str(view.lost),
    }


def _plain_line(view: VehicleView, now_ns: int) -> str:
    """`vehicle key=value ...`: every displayed value of one vehicle."""
    status = _status(view, now_ns)
    last = view.last or {}
    values = [f"{row.label}={fmt(last.get(row.field), row.spec)}" for row in ROWS]
    share = u_n_share(last)
    return " ".join(
        [
            view.vehicle,
            status["state"],
            status["regime"],
            f"t={status['t']}",
            *values,
            f"u_n_share={fmt(share, '.0%')}",
            f"rate={status['rate']}/s",
            f"latency_us={status['latency_us']}",
            f"missed={status['missed']}",
            f"lost={status['lost']}",
            "online" if view.alive else "offline",
        ]
    )


def _screen_block(view: VehicleView, now_ns: int, width: int) -> list[str]:
    """A vehicle's header line, a row with sparkline per signal, the u_n share and last event."""
    status = _status(view, now_ns)
    colour = _STATE_COLOURS.get(status["state"], "")
    online = "online" if view.alive else f"{_OFFLINE}offline{_RESET}"
    lines = [
        f"{_BOLD}{view.vehicle}{_RESET}  {online}  {colour}{status['state']}{_RESET}  "
        f"{status['regime']}  t {status['t']} s  {status['rate']} samples/s  latency "
        f"{status['latency_us']} us (max {status['latency_max_us']})  "
        f"missed {status['missed']} (lost in transit {status['lost']})"
    ]
    last = view.last or {}
    for row in ROWS:
        unit = view.error_unit() if row.field == "e" else row.unit
        value = fmt(last.get(row.field), row.spec)
        lines.append(f"  {row.label:9s}{value:>10s} {unit:4s} {sparkline(view.history[row.field], width)}")
    share = u_n_share(last)
    filled = 0 if share is None else round(share * 20)
    lines.append(
        f"  {'u_n share':9s}{fmt(share, '.0%'):>10s}      "
        f"[{'#' * filled}{'.' * (20 - filled)}] |u_n| / (|u_c| + |u_n|)"
    )
    if view.last_event:
        lines.append(f"  last event: {view.last_event}")
    lines.append("")
    return lines
