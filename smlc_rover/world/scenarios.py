"""Lead-vehicle trajectories and the named scenarios that use them.

A lead trajectory answers `state(t) -> (x, v, a)`: the lead's rear position [m],
speed [m/s] and acceleration [m/s^2] at time t. The ego's position is its front,
so x_lead - x_ego is the bumper-to-bumper gap.
"""

from __future__ import annotations

import bisect
import csv
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Protocol

import numpy as np

from smlc_rover.settings import ConfigError

LeadState = tuple[float, float, float]


class LeadTrajectory(Protocol):
    """Anything that gives the lead's (x, v, a) at time t."""

    def state(self, t: float) -> LeadState: ...


class PaperLead:
    """Paper eq. 46: x_d = t, then + 0.025 (t-20)^2 from 20 s, then - 0.025 (t-40)^2 from 40 s.

    The paper's third interval reads "40 <= t < 40"; it means t >= 40.
    """

    def state(self, t: float) -> LeadState:
        x, v, a = t, 1.0, 0.0
        if t >= 20.0:
            x += 0.025 * (t - 20.0) ** 2
            v += 0.05 * (t - 20.0)
            a += 0.05
        if t >= 40.0:
            x -= 0.025 * (t - 40.0) ** 2
            v -= 0.05 * (t - 40.0)
            a -= 0.05
        return (x, v, a)


class ConstantLead:
    """A reference that never moves: regulation to x = position (paper Scenario 2: 0)."""

    def __init__(self, position: float = 0.0) -> None:
        self.position = position

    def state(self, t: float) -> LeadState:
        return (self.position, 0.0, 0.0)


class TableLead:
    """A sampled trajectory, linearly interpolated; after the last sample it coasts at its speed."""

    def __init__(self, t: np.ndarray, x: np.ndarray, v: np.ndarray, a: np.ndarray) -> None:
        if len(t) < 2 or np.any(np.diff(t) <= 0):
            raise ValueError("a lead table needs at least two samples with increasing time")
        # Plain floats: `state` runs every control period, and indexing an array there would
        # box a NumPy scalar per read (the arithmetic is the same IEEE double either way).
        self._t, self._x, self._v, self._a = (np.asarray(c, dtype=float).tolist() for c in (t, x, v, a))

    @property
    def duration(self) -> float:
        """Time of the last sample."""
        return self._t[-1]

    def state(self, t: float) -> LeadState:
        ts, xs, vs, accels = self._t, self._x, self._v, self._a
        if t >= ts[-1]:
            return (xs[-1] + vs[-1] * (t - ts[-1]), vs[-1], 0.0)
        if t <= ts[0]:
            return (xs[0], vs[0], accels[0])
        i = bisect.bisect_right(ts, t) - 1  # the sample at or before t
        w = (t - ts[i]) / (ts[i + 1] - ts[i])
        return (
            xs[i] + w * (xs[i + 1] - xs[i]),
            vs[i] + w * (vs[i + 1] - vs[i]),
            accels[i] + w * (accels[i + 1] - accels[i]),
        )


def integrate_acceleration(
    accel: Callable[[float], float], x0: float, v0: float, duration: float, dt: float = 0.001
) -> TableLead:
    """Tabulate a lead from its acceleration profile; speed never goes below zero."""
    n = int(math.ceil(duration / dt)) + 1
    t = np.arange(n) * dt
    a = np.array([accel(ti) for ti in t])
    x, v = np.empty(n), np.empty(n)
    x[0], v[0] = x0, v0
    for i in range(1, n):
        vi = v[i - 1] + 0.5 * (a[i - 1] + a[i]) * dt
        if vi < 0.0:
            vi, a[i] = 0.0, 0.0
        v[i] = vi
        x[i] = x[i - 1] + 0.5 * (v[i - 1] + vi) * dt
    return TableLead(t, x, v, a)


def cosine_pulse(t: float, start: float, length: float, peak: float) -> float:
    """A raised-cosine acceleration pulse: smooth, changes speed by peak * length / 2."""
    if start <= t <= start + length:
        return peak * 0.5 * (1.0 - math.cos(2.0 * math.pi * (t - start) / length))
    return 0.0


def stop_and_go_accel(t: float) -> float:
    """Repeated 0 -> 2 m/s -> 0 cycles of 40 s with smooth +-0.5 m/s^2 pulses."""
    phase = t % 40.0
    return cosine_pulse(phase, 2.0, 8.0, 0.5) + cosine_pulse(phase, 22.0, 8.0, -0.5)


def lead_braking_accel(t: float) -> float:
    """Cruise at 2 m/s, then from 10 s brake at -3 m/s^2 (ramped in 0.2 s) to a standstill."""
    if t < 10.0:
        return 0.0
    return -3.0 * min(1.0, (t - 10.0) / 0.2)


class CutInLead:
    """A lead at 2 m/s; at `at` s a slower car (1.8 m/s) cuts in, halving the gap at once."""

    def __init__(self, gap0: float, speed: float = 2.0, at: float = 20.0) -> None:
        self.gap0, self.speed, self.at = gap0, speed, at

    def state(self, t: float) -> LeadState:
        if t < self.at:
            return (self.gap0 + self.speed * t, self.speed, 0.0)
        x_cut = 0.5 * self.gap0 + self.speed * self.at
        slower = 0.9 * self.speed
        return (x_cut + slower * (t - self.at), slower, 0.0)


class PeriodicLead:
    """A lead that repeats one drive cycle for ever, in closed form (no table, no drift).

    The cycle is a list of (length [s], speed change [m/s]) segments: 0 holds the speed,
    anything else is a raised-cosine acceleration pulse (`cosine_pulse`) of that length.
    The cycle must end at the speed it started with, so that the n-th repetition is the
    first one shifted by n times the cycle's distance: state(t) is exact at any t.
    """

    def __init__(self, segments: tuple[tuple[float, float], ...], x0: float = 0.0, v0: float = 0.0) -> None:
        if not segments or any(length <= 0 for length, _ in segments):
            raise ValueError("a periodic lead needs segments of positive length")
        if abs(sum(dv for _, dv in segments)) > 1e-12:
            raise ValueError("a periodic lead's cycle must end at the speed it started with")
        self.segments, self.x0, self.v0 = segments, x0, v0
        starts, x, v, t = [], 0.0, v0, 0.0
        for length, dv in segments:
            starts.append((t, x, v))
            t, x, v = t + length, x + v * length + dv * length / 2.0, v + dv
            if v < -1e-12:
                raise ValueError("a periodic lead never reverses")
        self._starts = starts
        self._times = [start for start, _, _ in starts]
        self.period, self.distance = t, x

    def state(self, t: float) -> LeadState:
        cycles, phase = divmod(max(t, 0.0), self.period)
        i = min(bisect.bisect_right(self._times, phase), len(self.segments)) - 1
        (start, x, v), (length, dv) = self._starts[i], self.segments[i]
        tau = phase - start
        w = 2.0 * math.pi / length
        peak = 2.0 * dv / length  # cosine_pulse's peak for a speed change of dv
        # a = peak/2 (1 - cos w tau), integrated twice from (x, v) at the segment's start
        a = peak * 0.5 * (1.0 - math.cos(w * tau))
        speed = v + peak * 0.5 * (tau - math.sin(w * tau) / w)
        position = x + v * tau + peak * 0.5 * (tau * tau / 2.0 + (math.cos(w * tau) - 1.0) / (w * w))
        # Speed is monotone within a segment and >= 0 at its ends: only round-off is below 0.
        return (self.x0 + cycles * self.distance + position, max(0.0, speed), a)


SOAK_CYCLE: tuple[tuple[float, float], ...] = (
    (6.0, 1.2),  # accelerate 0 -> 1.2 m/s (peak 0.4 m/s^2)
    (30.0, 0.0),  # cruise at 1.2 m/s
    (4.0, 0.6),  # accelerate 1.2 -> 1.8 m/s (peak 0.3 m/s^2)
    (20.0, 0.0),  # cruise at 1.8 m/s
    (4.0, -1.8),  # brake 1.8 -> 0 m/s (peak -0.9 m/s^2)
    (26.0, 0.0),  # wait at a standstill
)
"""The soak's 90 s drive cycle: 85.2 m, a mean of 0.95 m/s (81.8 km in 24 h). Its top speed
stays below the service's cruise.set_speed (2 m/s), which caps a follower."""


def load_lead_csv(path: str | Path) -> TableLead:
    """A lead from a CSV file with columns t,x and optionally v,a (derived when absent)."""
    path = Path(path)
    try:
        with path.open(newline="") as fh:
            rows = list(csv.DictReader(fh))
    except OSError as exc:
        raise ConfigError(f"lead CSV {path}: {exc.strerror}") from exc
    except (UnicodeDecodeError, csv.Error) as exc:  # binary or not UTF-8
        raise ConfigError(f"lead CSV {path}: not a UTF-8 text CSV ({exc})") from None
    if not rows or not {"t", "x"} <= set(rows[0]):
        raise ConfigError(f"lead CSV {path}: needs a header with columns t,x (optional v,a)")
    try:
        cols = {k: np.array([float(r[k]) for r in rows]) for k in ("t", "x", "v", "a") if k in rows[0]}
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"lead CSV {path}: a value is not a number ({exc})") from exc
    if any(not np.all(np.isfinite(c)) for c in cols.values()):
        raise ConfigError(f"lead CSV {path}: NaN or infinite values")
    t = cols["t"]
    if len(t) < 2 or np.any(np.diff(t) <= 0):
        raise ConfigError(f"lead CSV {path}: column t must increase, with at least two rows")
    v = cols["v"] if "v" in cols else np.gradient(cols["x"], t)
    a = cols["a"] if "a" in cols else np.gradient(v, t)
    return TableLead(t, cols["x"], v, a)


@dataclass(frozen=True)
class Scenario:
    """A named run: which plant, how long, where the lead goes, and the paper's settings for it."""

    name: str
    description: str
    plant: Literal["vehicle", "scenario2"]
    duration: float
    ego_initial: tuple[float, ...]
    headway: float
    standstill: float
    make_lead: Callable[[], LeadTrajectory]
    snr_db: float | None = None
    disturbance: bool = True
    paper: bool = False


REALISTIC_HEADWAY = 1.0
REALISTIC_STANDSTILL = 1.0
_EQUILIBRIUM_GAP = REALISTIC_STANDSTILL + REALISTIC_HEADWAY * 2.0

SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario(
            "paper-acc",
            "Paper Scenario 1: ramp-then-accelerate lead, eq. 46; h = 0, d0 = 0",
            "vehicle",
            60.0,
            (0.0, 0.0, 0.0),
            0.0,
            0.0,
            PaperLead,
            paper=True,
        ),
        Scenario(
            "paper-noise",
            "Paper Scenario 2: regulation of x1' = x2, x2' = -2x1 - x2 + e^x1 + u, 50 dB noise",
            "scenario2",
            30.0,
            (1.0, -1.0),
            0.0,
            0.0,
            ConstantLead,
            snr_db=50.0,
            disturbance=False,
            paper=True,
        ),
        Scenario(
            "stop-and-go",
            "Lead repeats 0 -> 2 m/s -> 0 every 40 s with smooth +-0.5 m/s^2 pulses",
            "vehicle",
            90.0,
            (0.0, 0.0, 0.0),
            REALISTIC_HEADWAY,
            REALISTIC_STANDSTILL,
            lambda: integrate_acceleration(stop_and_go_accel, REALISTIC_STANDSTILL, 0.0, 90.0),
        ),
        Scenario(
            "lead-braking",
            "Lead at 2 m/s brakes at -3 m/s^2 to a standstill at 10 s",
            "vehicle",
            30.0,
            (0.0, 2.0, 0.0),
            REALISTIC_HEADWAY,
            REALISTIC_STANDSTILL,
            lambda: integrate_acceleration(lead_braking_accel, _EQUILIBRIUM_GAP, 2.0, 30.0),
        ),
        Scenario(
            "cut-in",
            "A slower car cuts in at 20 s and the gap halves at once",
            "vehicle",
            60.0,
            (0.0, 2.0, 0.0),
            REALISTIC_HEADWAY,
            REALISTIC_STANDSTILL,
            lambda: CutInLead(_EQUILIBRIUM_GAP),
        ),
        Scenario(
            "soak",
            "Lead repeats a 90 s cycle for ever: 0 -> 1.2 m/s, cruise, 1.8 m/s, cruise, brake "
            "to a stop, wait; for runs of any length (smlc-rover soak)",
            "vehicle",
            3600.0,
            (0.0, 0.0, 0.0),
            REALISTIC_HEADWAY,
            REALISTIC_STANDSTILL,
            lambda: PeriodicLead(SOAK_CYCLE, REALISTIC_STANDSTILL),
        ),
    )
}


def csv_scenario(path: str | Path) -> Scenario:
    """A vehicle scenario whose lead follows a CSV trajectory, with the realistic headway.

    The ego starts at rest at x = 0; the run lasts as long as the file.
    """
    table = load_lead_csv(path)
    return Scenario(
        f"csv:{Path(path).name}",
        f"Lead from {path}",
        "vehicle",
        float(table.duration),
        (0.0, 0.0, 0.0),
        REALISTIC_HEADWAY,
        REALISTIC_STANDSTILL,
        lambda: table,
    )


def get_scenario(name: str) -> Scenario:
    """The scenario called `name`, or a ConfigError listing the known ones."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ConfigError(f"scenario {name!r} is unknown (known: {', '.join(SCENARIOS)})") from None
