"""The service's spacing error judged by the simulator's truth, as a recording streams in.

Under `smlc-sitl` with `truth.enabled`, the truth channel carries the world as it was
stepped. For each vehicle that has both, every ACTIVE sample of the follow regime (the one
that controls the spacing) is paired with the truth at the sample's own time stamp (the
vehicle's clock, the truth's `physics_time`, interpolated between its records):
e = gap - d0 - h v from the sample (what the service believed) and from the truth (what
happened), with h and d0 from the service's status. Running sums only, so a recording of
any length costs the same memory.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from smlc_rover.consumers.feed import Batch

POLICY_RETRY_S = 5.0
"""After a status query failed, ask again at the next sample this many seconds later."""

HELD_MAX = 30_000
"""Truth records held (the oldest go first) and samples waiting for the truth to reach their
time (beyond it they go unpaired), per vehicle: 300 s at 100 Hz."""

BEFORE_TRUTH_MAX = 1000
"""Follow samples held per vehicle until its first truth record arrives (10 s at 100 Hz):
the truth and the samples come from two publishers, with no order between them, so the
first samples the truth covers may arrive before it; older ones go unpaired."""

SpacingPolicy = tuple[float, float]
"""(headway h [s], standstill d0 [m]) of the service's spacing policy."""


class PolicyUnknown(RuntimeError):
    """A vehicle's spacing policy cannot be learned; the message says why."""


@dataclass(frozen=True, slots=True)
class SpacingVerdict:
    """One vehicle's spacing error [m] over its paired samples: believed, true, and the two apart."""

    vehicle: str
    samples: int
    believed_rms: float
    true_rms: float
    belief_vs_truth_rms: float
    min_true_gap: float
    headway: float
    standstill: float
    unpaired: int

    def line(self) -> str:
        """The verdict as one line of the recording's report."""
        return (
            f"  {self.vehicle}: spacing error over {self.samples} ACTIVE follow samples, judged by the "
            f"simulator's truth: believed rms {self.believed_rms:.4f} m, true rms {self.true_rms:.4f} m, "
            f"belief vs truth rms {self.belief_vs_truth_rms:.4f} m, smallest true gap "
            f"{self.min_true_gap:.3f} m (h {self.headway:g} s, d0 {self.standstill:g} m; "
            f"{self.unpaired} samples without truth at their time)"
        )


class _Pairing:
    """One vehicle's samples paired with the truth at their time stamps, as both arrive."""

    def __init__(self) -> None:
        self.policy: SpacingPolicy | None = None
        """(h, d0): set before the first sample is added."""
        self.truth: deque[tuple[float, float, float]] = deque(maxlen=HELD_MAX)  # (time, gap, speed)
        self.pending: deque[tuple[float, float, float]] = deque()  # (time, gap, speed) believed
        self.paired = self.unpaired = 0
        self.sum_believed = self.sum_true = self.sum_apart = 0.0
        self.min_gap = math.inf
        self.last_sample = -math.inf
        """The newest sample's time stamp: one going back is a restarted service."""

    def add_truth(self, time: float, gap: float, speed: float) -> None:
        """One truth record; a time that goes back is a new run of the simulator, whose truth
        the samples still waiting (of the old run) must not meet."""
        if self.truth and time < self.truth[-1][0]:
            self.truth.clear()
            self.unpaired += len(self.pending)
            self.pending.clear()
        self.truth.append((time, gap, speed))
        self._pair()

    def add_sample(self, time: float, gap: float, speed: float) -> None:
        """One ACTIVE sample's believed gap and speed at its own time stamp."""
        if len(self.pending) >= HELD_MAX:
            self.unpaired += 1
            return
        if time < self.last_sample:  # the service restarted: its old samples go unpaired
            self.unpaired += len(self.pending)
            self.pending.clear()
        self.last_sample = time
        self.pending.append((time, gap, speed))
        self._pair()

    def _pair(self) -> None:
        """Pair every pending sample the truth has reached; drop the truth behind them."""
        truth, pending = self.truth, self.pending
        if self.policy is None:
            return
        headway, standstill = self.policy
        while pending and truth and truth[-1][0] >= pending[0][0]:
            time, gap_believed, speed_believed = pending.popleft()
            while len(truth) > 1 and truth[1][0] <= time:
                truth.popleft()
            t0, g0, v0 = truth[0]
            if t0 > time:  # before the truth began
                self.unpaired += 1
                continue
            t1, g1, v1 = truth[1] if len(truth) > 1 else truth[0]
            w = (time - t0) / (t1 - t0) if t1 > t0 else 0.0
            gap = g0 + w * (g1 - g0)
            true = gap - standstill - headway * (v0 + w * (v1 - v0))
            believed = gap_believed - standstill - headway * speed_believed
            self.paired += 1
            self.sum_believed += believed * believed
            self.sum_true += true * true
            self.sum_apart += (believed - true) ** 2
            self.min_gap = min(self.min_gap, gap)

    def verdict(self, vehicle: str, policy: SpacingPolicy) -> SpacingVerdict:
        """The figures so far (samples still waiting for the truth count as unpaired)."""
        n = self.paired

        def rms(total: float) -> float:
            return math.sqrt(total / n) if n else math.nan

        return SpacingVerdict(
            vehicle,
            n,
            rms(self.sum_believed),
            rms(self.sum_true),
            rms(self.sum_apart),
            self.min_gap if n else math.nan,
            *policy,
            self.unpaired + len(self.pending),
        )


class TruthScore:
    """Judges each vehicle whose truth is recorded; `policy_of(vehicle)` gives its (h, d0) or
    raises PolicyUnknown with the reason. It is asked at the vehicle's first ACTIVE follow
    sample after its first truth record (or at that record, if follow samples arrived before
    it: they wait, BEFORE_TRUTH_MAX at most), and after a failure again POLICY_RETRY_S later
    (`clock`, monotonic seconds); a service restart (its time going back) asks again."""

    def __init__(
        self, policy_of: Callable[[str], SpacingPolicy], clock: Callable[[], float] = time.monotonic
    ) -> None:
        self._policy_of = policy_of
        self._clock = clock
        self._pairings: dict[str, _Pairing] = {}
        self._failed: dict[str, tuple[str, float]] = {}  # vehicle -> (why, when)
        self._before_truth: dict[str, deque[tuple[float, float, float]]] = {}
        """Follow samples (time, gap, speed) of vehicles without a truth record yet."""
        self._lost_before_truth: dict[str, int] = {}  # ... and how many of them the bound dropped

    def add(self, batch: Batch) -> None:
        """The batch's truth records first, then its samples."""
        for record in batch.truth:
            pairing = self._pairings.get(record["vehicle"])
            if pairing is None:
                pairing = self._start(record["vehicle"])
            pairing.add_truth(record["physics_time"], record["gap"], record["ego_speed"])
        for sample in batch.samples:
            if sample["state"] != "ACTIVE" or sample["regime"] != "follow":
                continue
            if sample["gap"] is None or sample["ego_speed"] is None:
                continue
            vehicle = sample["vehicle"]
            pairing = self._pairings.get(vehicle)
            if pairing is None:
                self._hold(vehicle, (sample["time"], sample["gap"], sample["ego_speed"]))
                continue
            if sample["time"] < pairing.last_sample:
                pairing.policy = None  # a restarted service may follow another policy
            if self._known(vehicle, pairing):
                pairing.add_sample(sample["time"], sample["gap"], sample["ego_speed"])
            else:
                pairing.unpaired += 1

    def _hold(self, vehicle: str, believed: tuple[float, float, float]) -> None:
        """Keep a follow sample of a vehicle whose truth has not arrived yet (the oldest go,
        counted, beyond BEFORE_TRUTH_MAX)."""
        held = self._before_truth.setdefault(vehicle, deque())
        if len(held) >= BEFORE_TRUTH_MAX:
            held.popleft()
            self._lost_before_truth[vehicle] = self._lost_before_truth.get(vehicle, 0) + 1
        held.append(believed)

    def _start(self, vehicle: str) -> _Pairing:
        """The pairing of a vehicle at its first truth record, with the samples held for it."""
        pairing = self._pairings[vehicle] = _Pairing()
        pairing.unpaired = self._lost_before_truth.pop(vehicle, 0)
        held = self._before_truth.pop(vehicle, ())
        if held and self._known(vehicle, pairing):
            for believed in held:
                pairing.add_sample(*believed)
        else:
            pairing.unpaired += len(held)
        return pairing

    def _known(self, vehicle: str, pairing: _Pairing) -> bool:
        """Whether the vehicle's policy is known, asking for it if it is due."""
        if pairing.policy is not None:
            return True
        failed = self._failed.get(vehicle)
        if failed is not None and self._clock() - failed[1] < POLICY_RETRY_S:
            return False
        try:
            pairing.policy = self._policy_of(vehicle)
        except PolicyUnknown as exc:
            self._failed[vehicle] = (str(exc), self._clock())
            return False
        self._failed.pop(vehicle, None)
        return True

    @property
    def problems(self) -> dict[str, str]:
        """Vehicles with truth but no verdict, and why."""
        why = {v: reason for v, (reason, _) in self._failed.items() if self._pairings[v].policy is None}
        for vehicle, pairing in self._pairings.items():
            if pairing.policy is None and vehicle not in why:
                why[vehicle] = "no ACTIVE follow sample of it (is truth.vehicle_id its telemetry.vehicle_id?)"
        return dict(sorted(why.items()))

    def verdicts(self) -> list[SpacingVerdict]:
        """One verdict per vehicle judged, by vehicle id."""
        return [p.verdict(v, p.policy) for v, p in sorted(self._pairings.items()) if p.policy is not None]
