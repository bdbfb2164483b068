"""`smlc-rover soak`: the demo's rig (SITL in lockstep, the service, a subscriber) for hours.

The SITL runs the `soak` scenario (a lead that repeats a 90 s drive cycle for ever, with
the disturbance) and publishes its truth on Zenoh; the service drives it in lockstep.
Nothing of the run is kept: the subscriber is drained in batches and each interval of
simulated time (an hour by default) is reduced to one row of running statistics, so the
soak's own memory does not grow with the run. At the end the checks: k and alpha below
their configured caps, no collision, the resident memory of both processes flat.

Resident memory is sampled from /proc: the rig's own process (the service's thread, the
subscriber and these statistics; the service's memory is part of it) and the SITL's.
"Flat" is stated as a bound: the largest RSS of the last window (the last interval, or
the second half of a run of fewer than two intervals) exceeds the largest of the first
window by at most `memory_growth_mb`.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

from smlc_rover.proc_stats import memory_mb
from smlc_rover.rig.demo import Rig, RigError, demo_service_config, open_rig
from smlc_rover.rig.truth_tap import TruthTap
from smlc_rover.service.config import ServiceConfig
from smlc_rover.settings import updated

SOAK_SCENARIO = "soak"
DRAIN_S = 0.25
"""Wall seconds between two drains of the subscriber and samples of both processes' resident
memory (the wait is on the SITL's exit)."""
TRUTH_PERIOD = 0.1
"""Simulated seconds between two truth records of the SITL (10 Hz)."""
DEFAULT_MEMORY_GROWTH_MB = 8.0
DEFAULT_MEMORY_MAX_MB = 400.0


@dataclass(frozen=True)
class SoakLimits:
    """The bounds the soak checks besides the controller's caps (from the service config)."""

    memory_growth_mb: float = DEFAULT_MEMORY_GROWTH_MB
    memory_max_mb: float = DEFAULT_MEMORY_MAX_MB


def soak_service_config(overrides: Sequence[str] = ()) -> ServiceConfig:
    """The demo's settings for the soak scenario (vehicle id `soak`), then `overrides`.

    The lead drives 81.8 km in 24 h: within the default limits.max_position (1e5 m).
    """
    demo = demo_service_config(SOAK_SCENARIO)
    return updated(replace(demo, telemetry=replace(demo.telemetry, vehicle_id="soak")), overrides=overrides)


class Extremes:
    """Running min and max of one figure (None until a value arrives)."""

    __slots__ = ("low", "high")

    def __init__(self) -> None:
        self.low: float | None = None
        self.high: float | None = None

    def add(self, value: float | None) -> None:
        if value is None or not math.isfinite(value):
            return
        self.low = value if self.low is None else min(self.low, value)
        self.high = value if self.high is None else max(self.high, value)

    def merge(self, other: Extremes) -> None:
        self.add(other.low)
        self.add(other.high)


class Rms:
    """Running root mean square and largest magnitude."""

    __slots__ = ("n", "sum_sq", "peak")

    def __init__(self) -> None:
        self.n, self.sum_sq, self.peak = 0, 0.0, 0.0

    def add(self, value: float | None) -> None:
        if value is None or not math.isfinite(value):
            return
        self.n += 1
        self.sum_sq += value * value
        self.peak = max(self.peak, abs(value))

    def rms(self) -> float | None:
        return math.sqrt(self.sum_sq / self.n) if self.n else None


EXTREMES = ("k", "alpha", "q", "gap", "true_gap", "rss_rig", "rss_sitl")
"""The figures of an interval kept as min and max (gap: the service's estimate; true_gap: the
SITL's truth; rss_*: resident memory [MB] of the rig's process and of the SITL's)."""
COUNTS = (
    "samples",
    "active",
    "with_throttle",
    "saturated",
    "truth_records",
    "collisions",
    "failsafe_entries",
    "missing_periods",
    "backlog_max",
)
"""backlog_max: the most items (samples, events, truth records) one drain took in the interval:
what had piled up in the rig's process since the drain before. The rig's RSS keeps the high-water
mark of that backlog (docs/hardening.md, "Where the rig's memory goes"), so a step in rss_rig
next to a large backlog_max is the soak's own consumer falling behind, not the service."""


class Interval:
    """The running statistics of one interval of simulated time; `row` reduces it.

    `error` is the service's spacing error e (what it believed, ACTIVE and following);
    `true_error` e = gap - d0 - h v from the SITL's truth.
    """

    def __init__(self, index: int, start: float, end: float) -> None:
        self.index, self.start, self.end = index, start, end
        self.count = dict.fromkeys(COUNTS, 0)
        self.extremes = {name: Extremes() for name in EXTREMES}
        self.error, self.true_error = Rms(), Rms()
        self.wall_start: float | None = None
        self.wall_end: float | None = None
        self.counters_start: dict[str, int] = {}
        self.counters_end: dict[str, int] = {}

    def row(self) -> dict[str, Any]:
        """One row of the report (plain numbers; None where nothing arrived)."""
        wall = (
            self.wall_end - self.wall_start
            if self.wall_start is not None and self.wall_end is not None
            else None
        )
        missed = self.counters_end.get("missed_periods", 0) - self.counters_start.get("missed_periods", 0)
        count, x = self.count, self.extremes
        return {
            "from_s": self.start,
            "to_s": self.end,
            "samples": count["samples"],
            "active_share": count["active"] / count["samples"] if count["samples"] else None,
            "k_min": x["k"].low,
            "k_max": x["k"].high,
            "alpha_min": x["alpha"].low,
            "alpha_max": x["alpha"].high,
            "q_min": x["q"].low,
            "q_max": x["q"].high,
            "e_rms": self.error.rms(),
            "e_max": self.error.peak if self.error.n else None,
            "e_true_rms": self.true_error.rms(),
            "e_true_max": self.true_error.peak if self.true_error.n else None,
            "truth_records": count["truth_records"],
            "min_gap": x["gap"].low,
            "min_true_gap": x["true_gap"].low,
            "collisions": count["collisions"],
            "saturated_share": (
                count["saturated"] / count["with_throttle"] if count["with_throttle"] else None
            ),
            "failsafe_entries": count["failsafe_entries"],
            "missed_periods": missed,
            "periods_without_sample": count["missing_periods"],
            "rss_rig_mb": x["rss_rig"].high,
            "rss_sitl_mb": x["rss_sitl"].high,
            "backlog_max": count["backlog_max"],
            "wall_s": wall,
            "realtime_factor": (self.end - self.start) / wall if wall else None,
        }


class SoakStats:
    """Folds samples, events, truth records and memory samples into per-interval rows.

    Memory is O(intervals), never O(samples): rows are small and a run of H hours with
    hourly rows has H of them.
    """

    def __init__(
        self, duration: float, interval: float, dt: float, headway: float, standstill: float
    ) -> None:
        self.duration, self.interval, self.dt = duration, interval, dt
        self.headway, self.standstill = headway, standstill
        self.intervals: dict[int, Interval] = {}
        self.latest_time = -math.inf
        self._last_gap: float | None = None
        self.first_k: float | None = None
        self.first_alpha: float | None = None
        self.last_k: float | None = None
        self.last_alpha: float | None = None
        self.samples = 0
        self.by_regime: dict[str, dict[str, Extremes]] = {}
        """k and alpha of each regime's controller (follow and cruise learn apart)."""
        self.memory_window = min(interval, duration / 2.0)
        """Simulated seconds of a memory window: an interval, or half a run shorter than two."""
        self.memory: dict[int, dict[str, Extremes]] = {}
        """RSS extremes per memory window (O(windows), like the rows)."""

    def at(self, t: float) -> Interval:
        """The interval holding simulated time t (the last one holds the run's end)."""
        last = max(0, math.ceil(self.duration / self.interval) - 1)
        index = min(last, max(0, int(t // self.interval)))
        found = self.intervals.get(index)
        if found is None:
            start = index * self.interval
            found = Interval(index, start, min(self.duration, start + self.interval))
            self.intervals[index] = found
        return found

    def add_sample(self, sample: dict[str, Any]) -> None:
        t = sample["time"]
        row = self.at(t)
        row.count["samples"] += 1
        self.samples += 1
        if t > self.latest_time:
            if math.isfinite(self.latest_time):
                row.count["missing_periods"] += max(0, round((t - self.latest_time) / self.dt) - 1)
            self.latest_time = t
        k, alpha = sample.get("k"), sample.get("alpha")
        row.extremes["k"].add(k)
        row.extremes["alpha"].add(alpha)
        regime = self.by_regime.setdefault(
            sample.get("regime") or "none", {"k": Extremes(), "alpha": Extremes()}
        )
        regime["k"].add(k)
        regime["alpha"].add(alpha)
        row.extremes["q"].add(sample.get("q"))
        if k is not None:
            self.first_k = k if self.first_k is None else self.first_k
            self.last_k = k
        if alpha is not None:
            self.first_alpha = alpha if self.first_alpha is None else self.first_alpha
            self.last_alpha = alpha
        row.extremes["gap"].add(sample.get("gap"))
        if sample["state"] == "ACTIVE":
            row.count["active"] += 1
            if sample.get("regime") == "follow":
                row.error.add(sample.get("e"))
        if sample.get("throttle") is not None:
            row.count["with_throttle"] += 1
            row.count["saturated"] += bool(sample.get("saturated"))

    def add_event(self, event: dict[str, Any]) -> None:
        if event.get("kind") == "transition" and event.get("to_state") == "FAILSAFE":
            self.at(event.get("time") or 0.0).count["failsafe_entries"] += 1

    def add_truth(self, t: float, gap: float, ego_speed: float) -> None:
        row = self.at(t)
        row.count["truth_records"] += 1
        row.extremes["true_gap"].add(gap)
        row.true_error.add(gap - self.standstill - self.headway * ego_speed)
        if gap <= 0.0 and (self._last_gap is None or self._last_gap > 0.0):
            row.count["collisions"] += 1
        self._last_gap = gap

    def add_backlog(self, items: int) -> None:
        """One drain took `items`: the interval of the latest sample keeps the largest."""
        row = self.at(max(self.latest_time, 0.0))
        row.count["backlog_max"] = max(row.count["backlog_max"], items)

    def add_memory(self, rig_mb: float | None, sitl_mb: float | None) -> None:
        t = max(self.latest_time, 0.0)
        row = self.at(t)
        last = max(1, math.ceil(self.duration / self.memory_window - 1e-9)) - 1
        window = self.memory.setdefault(
            min(last, int(t // self.memory_window)), {"rss_rig": Extremes(), "rss_sitl": Extremes()}
        )
        for name, value in (("rss_rig", rig_mb), ("rss_sitl", sitl_mb)):
            row.extremes[name].add(value)
            window[name].add(value)

    def mark(self, wall: float, counters: dict[str, int]) -> None:
        """Stamp the wall clock and the service's counters on the interval of the latest sample."""
        row = self.at(max(self.latest_time, 0.0))
        if row.wall_start is None:
            previous = self.intervals.get(row.index - 1)
            row.wall_start = previous.wall_end if previous and previous.wall_end else wall
            row.counters_start = previous.counters_end if previous else {}
        row.wall_end, row.counters_end = wall, counters

    def rows(self) -> list[dict[str, Any]]:
        return [self.intervals[i].row() for i in sorted(self.intervals)]

    def memory_windows(self) -> dict[str, dict[str, float | None]]:
        """Largest RSS of the first and the last memory window, per process (None with fewer
        than two windows sampled)."""
        windows = [self.memory[i] for i in sorted(self.memory)]
        out: dict[str, dict[str, float | None]] = {}
        for name in ("rss_rig", "rss_sitl"):
            first, last = Extremes(), Extremes()
            if len(windows) >= 2:
                first.merge(windows[0][name])
                last.merge(windows[-1][name])
            out[name] = {
                "first_mb": first.high,
                "last_mb": last.high,
                "growth_mb": (
                    last.high - first.high if first.high is not None and last.high is not None else None
                ),
            }
        return out


def memory_verdict(
    windows: dict[str, dict[str, float | None]], peaks: dict[str, float | None], limits: SoakLimits
) -> list[str]:
    """The memory bounds broken, each as a message naming the bound (empty: all held)."""
    failures = []
    for name, what in (
        ("rss_rig", "the rig's process (service, subscriber)"),
        ("rss_sitl", "the SITL's process"),
    ):
        growth = windows[name]["growth_mb"]
        if growth is not None and growth > limits.memory_growth_mb:
            failures.append(
                f"memory of {what} grew by {growth:.1f} MB from the first window to "
                f"the last: beyond the bound memory_growth_mb = "
                f"{limits.memory_growth_mb:g} MB"
            )
        peak = peaks.get(name)
        if peak is not None and peak > limits.memory_max_mb:
            failures.append(
                f"memory of {what} reached {peak:.1f} MB: beyond the bound "
                f"memory_max_mb = {limits.memory_max_mb:g} MB"
            )
    return failures


def _counters(rig: Rig) -> dict[str, int]:
    """A copy of the service's counters (another thread adds to them)."""
    while True:
        try:
            return dict(rig.service.counters)
        except RuntimeError:  # a key was added during the copy
            continue


def run_soak(
    hours: float,
    interval: float = 3600.0,
    overrides: Sequence[str] = (),
    limits: SoakLimits = SoakLimits(),
    on_row: Any = None,
) -> dict[str, Any]:
    """Run the soak for `hours` simulated hours; the report (rows, totals, checks, failures).

    `on_row(row)` is called with each interval's row as soon as the run has left it.
    """
    from smlc_rover.rig.bench import machine
    from smlc_rover.world.scenarios import get_scenario

    host = machine()  # with the load as the run starts
    duration = hours * 3600.0
    config = soak_service_config(overrides)
    dt = config.control.period
    prefix, vehicle = config.telemetry.prefix, config.telemetry.vehicle_id
    scenario = get_scenario(SOAK_SCENARIO)
    stats = SoakStats(duration, interval, dt, config.spacing.headway, config.spacing.standstill)
    peaks: dict[str, float | None] = {"rss_rig": None, "rss_sitl": None}
    wall_start = time.monotonic()
    received = 0
    reported = -1

    def drain(rig: Rig, tap: TruthTap) -> None:
        nonlocal received, reported
        samples, events = rig.subscriber.take_samples(), rig.subscriber.take_events()
        received += len(samples) + len(events)
        for sample in samples:
            stats.add_sample(sample)
        for event in events:
            stats.add_event(event)
        truth = tap.take()
        for t, gap, speed in truth:
            stats.add_truth(t, gap, speed)
        stats.add_backlog(len(samples) + len(events) + len(truth))
        stats.mark(time.monotonic(), _counters(rig))
        current = stats.at(max(stats.latest_time, 0.0)).index
        while on_row is not None and reported < current - 1:
            reported += 1
            if reported in stats.intervals:
                on_row(stats.intervals[reported].row())

    def sample_memory(rig: Rig) -> None:
        assert rig.sitl is not None
        figures = {
            "rss_rig": memory_mb(os.getpid()).get("rss_mb"),
            "rss_sitl": memory_mb(rig.sitl.pid).get("rss_mb"),
        }
        for name, value in figures.items():
            if value is not None:
                peaks[name] = max(peaks[name] or 0.0, value)
        stats.add_memory(figures["rss_rig"], figures["rss_sitl"])

    tap = TruthTap(prefix, vehicle)
    sitl_set = tap.sitl_settings(TRUTH_PERIOD)  # straight to the tap
    try:
        with open_rig(config, SOAK_SCENARIO, duration, ["--lockstep"], sitl_set=sitl_set) as rig:
            stats.mark(rig.start, _counters(rig))  # the first interval's wall time starts here
            while True:
                code = rig.wait_sitl(DRAIN_S)
                if code is None:  # the resident memory of both, at every drain
                    sample_memory(rig)
                drain(rig, tap)
                if code is not None:
                    break
            if code != 0:
                raise RigError(f"smlc-sitl exited with {code} at t = {stats.latest_time:.2f} s")
            wall = time.monotonic() - rig.start
            rig.stop()
            rig.wait_received(lambda: received + len(rig.subscriber.samples()) + len(rig.subscriber.events()))
            tap.wait_last(duration - config.control.period / 2, timeout=5.0)
            drain(rig, tap)
            telemetry = rig.service.telemetry.stats() if rig.service.telemetry is not None else {}
            counters = _counters(rig)
            misses = sum(rig.subscriber.misses.values())
    finally:
        tap.close()
    rows = stats.rows()
    if on_row is not None:
        for row in rows[reported + 1 :]:
            on_row(row)
    host["load_1min_end"] = os.getloadavg()[0]
    return _report(
        host,
        hours,
        interval,
        config,
        scenario,
        stats,
        rows,
        peaks,
        limits,
        wall,
        time.monotonic() - wall_start,
        counters,
        telemetry,
        misses,
        tap.overflow,
    )


def _report(
    host: dict[str, Any],
    hours: float,
    interval: float,
    config: ServiceConfig,
    scenario: Any,
    stats: SoakStats,
    rows: list[dict[str, Any]],
    peaks: dict[str, float | None],
    limits: SoakLimits,
    wall: float,
    wall_total: float,
    counters: dict[str, int],
    telemetry: dict[str, int],
    misses: int,
    truth_lost: int,
) -> dict[str, Any]:
    """The soak's report: totals over the rows, the checks and the failures naming their bound."""
    smlc = config.controller.smlc
    caps = {
        "follow": ("controller.smlc", smlc),
        "cruise": ("cruise.controller.smlc", config.cruise.controller.smlc),
    }

    def over(key: str, pick: Any) -> Any:
        values = [row[key] for row in rows if row[key] is not None]
        return pick(values) if values else None

    duration = hours * 3600.0
    totals = {
        "simulated_s": stats.latest_time if math.isfinite(stats.latest_time) else 0.0,
        "samples": stats.samples,
        "expected_samples": round(duration / config.control.period) + 1,
        "k_first": stats.first_k,
        "k_last": stats.last_k,
        "k_min": over("k_min", min),
        "k_max": over("k_max", max),
        "k_cap": smlc.k_max,
        "alpha_first": stats.first_alpha,
        "alpha_last": stats.last_alpha,
        "alpha_min": over("alpha_min", min),
        "alpha_max": over("alpha_max", max),
        "alpha_cap": smlc.alpha_max,
        "q_min": over("q_min", min),
        "q_max": over("q_max", max),
        "e_true_max": over("e_true_max", max),
        "min_gap": over("min_gap", min),
        "min_true_gap": over("min_true_gap", min),
        "collisions": sum(r["collisions"] for r in rows),
        "failsafe_entries": sum(r["failsafe_entries"] for r in rows),
        "missed_periods": counters.get("missed_periods", 0),
        "periods_without_sample": sum(r["periods_without_sample"] for r in rows),
        "truth_records": sum(r["truth_records"] for r in rows),
        "truth_expected": math.floor(duration / TRUTH_PERIOD + 1e-6) + 1,
        "truth_overflow": truth_lost,
        "telemetry_dropped": telemetry.get("dropped", 0),
        "telemetry_missed": misses,
        "rss_rig_peak_mb": peaks["rss_rig"],
        "rss_sitl_peak_mb": peaks["rss_sitl"],
        "wall_s": wall,
        "wall_total_s": wall_total,
        "realtime_factor": duration / wall if wall > 0 else None,
    }
    memory = stats.memory_windows()
    failures = []
    by_regime = {
        regime: {
            f"{name}_{end}": getattr(x, attr)
            for name, x in figures.items()
            for end, attr in (("min", "low"), ("max", "high"))
        }
        for regime, figures in sorted(stats.by_regime.items())
    }
    totals["by_regime"] = by_regime
    for regime, (section, law) in caps.items():
        for name in ("k", "alpha"):
            reached, cap = by_regime.get(regime, {}).get(f"{name}_max"), getattr(law, f"{name}_max")
            if reached is not None and reached >= cap:
                failures.append(
                    f"{name} of the {regime} regime reached {reached:g}: the bound is "
                    f"its cap {section}.{name}_max = {cap:g}"
                )
    if totals["collisions"]:
        failures.append(
            f"{totals['collisions']} collision(s): the true gap reached 0 m "
            f"(min {totals['min_true_gap']:.3f} m); the bound is no collision"
        )
    if not totals["truth_records"]:
        failures.append("no truth record arrived from the SITL: collisions cannot be ruled out")
    failures += memory_verdict(memory, peaks, limits)
    return {
        "command": "smlc-rover soak",
        "scenario": scenario.name,
        "scenario_description": scenario.description,
        "hours": hours,
        "interval_s": interval,
        "limits": {
            "k_cap": smlc.k_max,
            "alpha_cap": smlc.alpha_max,
            "cruise_k_cap": config.cruise.controller.smlc.k_max,
            "cruise_alpha_cap": config.cruise.controller.smlc.alpha_max,
            "memory_growth_mb": limits.memory_growth_mb,
            "memory_max_mb": limits.memory_max_mb,
        },
        "machine": host,
        "rows": rows,
        "totals": totals,
        "memory": {**memory, "window_s": stats.memory_window},
        "service_counters": counters,
        "failures": failures,
        "ok": not failures,
    }


ROW_COLUMNS = (
    ("to_s", "t_end_s", "{:.0f}"),
    ("k_min", "k_min", "{:.4f}"),
    ("k_max", "k_max", "{:.4f}"),
    ("alpha_min", "a_min", "{:.4f}"),
    ("alpha_max", "a_max", "{:.4f}"),
    ("q_min", "q_min", "{:.2f}"),
    ("q_max", "q_max", "{:.2f}"),
    ("e_true_rms", "etrue_rms", "{:.4f}"),
    ("e_true_max", "etrue_max", "{:.4f}"),
    ("min_true_gap", "gap_min", "{:.3f}"),
    ("collisions", "coll", "{}"),
    ("saturated_share", "sat", "{:.3f}"),
    ("failsafe_entries", "fs", "{}"),
    ("missed_periods", "miss", "{}"),
    ("periods_without_sample", "nosamp", "{}"),
    ("rss_rig_mb", "rss_rig", "{:.1f}"),
    ("rss_sitl_mb", "rss_sitl", "{:.1f}"),
    ("backlog_max", "backlog", "{}"),
    ("wall_s", "wall_s", "{:.0f}"),
    ("realtime_factor", "x_rt", "{:.2f}"),
)


def format_row(row: dict[str, Any]) -> str:
    """One row of the human table."""
    cells = []
    for key, title, fmt in ROW_COLUMNS:
        value = row[key]
        cells.append(("-" if value is None else fmt.format(value)).rjust(max(len(title), 7)))
    return " ".join(cells)


def format_header() -> str:
    return " ".join(title.rjust(max(len(title), 7)) for _, title, _ in ROW_COLUMNS)


def _mb(value: float | None) -> str:
    return "not measured" if value is None else f"{value:.1f} MB"


def format_report(report: dict[str, Any]) -> str:
    """The human table and totals."""
    t, m, lim = report["totals"], report["memory"], report["limits"]
    lines = [
        f"soak: {report['hours']:g} simulated h of '{report['scenario']}' in lockstep, "
        f"{t['wall_s']:.0f} s wall ({t['realtime_factor']:.2f}x real time) on "
        f"{report['machine']['cpu']} ({report['machine']['cores']} cores, Python "
        f"{report['machine']['python']})",
        format_header(),
    ]
    lines += [format_row(row) for row in report["rows"]]
    lines += [
        f"k      {t['k_first']} -> {t['k_last']} (range {t['k_min']}..{t['k_max']}, cap "
        f"{lim['k_cap']:g}); by regime {t['by_regime']}",
        f"alpha  {t['alpha_first']} -> {t['alpha_last']} (range {t['alpha_min']}..{t['alpha_max']},"
        f" cap {lim['alpha_cap']:g})",
        f"q      {t['q_min']}..{t['q_max']}",
        f"gap    min {t['min_true_gap']} m true, {t['min_gap']} m estimated; "
        f"{t['collisions']} collisions; true spacing error max {t['e_true_max']} m",
        f"service {t['samples']} samples of {t['expected_samples']} periods, "
        f"{t['periods_without_sample']} periods without one, {t['failsafe_entries']} FAILSAFE "
        f"entries, {t['missed_periods']} missed periods; telemetry dropped "
        f"{t['telemetry_dropped']}, missed {t['telemetry_missed']}; truth records "
        f"{t['truth_records']} of {t['truth_expected']} (overflow {t['truth_overflow']})",
    ]
    for name, what in (("rss_rig", "rig (service)"), ("rss_sitl", "SITL")):
        w = m[name]
        lines.append(
            f"memory {what}: max of the first {m['window_s']:g} s {_mb(w['first_mb'])}, "
            f"of the last {_mb(w['last_mb'])}, growth {_mb(w['growth_mb'])} (bound "
            f"{lim['memory_growth_mb']:g} MB), peak {_mb(t[name + '_peak_mb'])} (bound "
            f"{lim['memory_max_mb']:g} MB)"
        )
    lines.append("OK: every bound held" if report["ok"] else "FAILED: " + "; ".join(report["failures"]))
    return "\n".join(lines)
