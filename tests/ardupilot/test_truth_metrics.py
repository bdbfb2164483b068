"""truth_metrics.figures on a synthetic run: samples paired with the truth on the vehicle's clock."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from rig import Recorder
from truth_metrics import figures

HEADWAY, STANDSTILL = 1.0, 1.0
PHYSICS_START = 40.0  # s: the vehicle's clock when the scenario starts (ArduPilot booted before)
WALL_START = 1.8e9


def _gap(t: float) -> float:
    return 3.0 + 0.05 * math.sin(2 * math.pi * t / 3.0)


def _speed(t: float) -> float:
    return 2.0 + 0.1 * math.cos(2 * math.pi * t / 5.0)


def _wall(t: float) -> float:
    """The wall time of scenario time t: the vehicle's clock stalls 0.3 s at t = 12 s and
    catches up over the next second (a loaded real-time SITL: not rate 1 against the wall)."""
    lag = 0.3 * (1.0 - (t - 12.0)) if 12.0 <= t < 13.0 else 0.0
    return WALL_START + t + lag


def _truth(duration: float) -> list[dict[str, Any]]:
    records = []
    for i in range(round(duration / 0.01) + 1):
        t = i * 0.01
        records.append(
            {
                "seq": i,
                "time": t,
                "physics_time": PHYSICS_START + t,
                "wall_time": _wall(t),
                "gap": _gap(t),
                "ego_speed": _speed(t),
                "throttle": 0.1,
            }
        )
    return records


def _sample(seq: int, t: float) -> dict[str, Any]:
    """An ACTIVE sample whose belief is exactly the truth at its vehicle-clock stamp."""
    return {
        "seq": seq,
        "time": PHYSICS_START + t,
        "state": "ACTIVE",
        "e": 0.0,
        "gap": _gap(t),
        "ego_speed": _speed(t),
        "u_c": 0.1,
        "u_n": 0.9,
        "throttle": 0.1,
    }


def _run(stamps_t: np.ndarray, publish_interval: float, seed: int = 1) -> Recorder:
    """Samples at scenario times `stamps_t`, each arriving when a `publish_interval` timer
    fires after its step, plus a random transport delay: arrival order is seq order."""
    rng = np.random.default_rng(seed)
    samples, last = [], -math.inf
    for seq, t in enumerate(stamps_t):
        step_wall = _wall(float(t)) + 0.002  # the position's transport to the service
        fired = math.ceil((step_wall - WALL_START) / publish_interval) * publish_interval + WALL_START
        last = max(last, fired + float(rng.uniform(0.0, 0.05)))
        samples.append((last, _sample(seq, round(float(t), 3))))
    return Recorder(samples=samples, truth=_truth(30.0))


STAMPS = np.arange(0.0, 30.0, 0.01) + 0.004  # between truth records, on ms as time_boot_ms


@pytest.mark.parametrize("publish_interval", [0.005, 0.02, 0.1])
def test_the_belief_is_judged_at_its_own_time_not_at_its_arrival(publish_interval: float) -> None:
    """A belief equal to the truth at its stamp scores ~0 whatever the delivery delay and a
    vehicle clock that stalled against the wall clock (paired by arrival: 4-11 mm here)."""
    figs = figures(_run(STAMPS, publish_interval), HEADWAY, STANDSTILL, since=5.0)
    assert figs.belief_vs_truth_rms < 2e-5, figs.line()  # linear interpolation of the truth
    assert figs.active_samples == int(np.sum((STAMPS >= 5.0) & (STAMPS <= 30.0)))


def test_samples_before_the_truth_or_since_are_left_out() -> None:
    stamps = np.arange(-2.0, 20.0, 0.01) + 0.004  # ACTIVE before the scenario (no truth yet)
    figs = figures(_run(stamps, 0.02), HEADWAY, STANDSTILL, since=10.0)
    assert figs.active_samples == int(np.sum(stamps >= 10.0))
    assert figs.belief_vs_truth_rms < 2e-5, figs.line()


def test_a_step_without_a_new_stamp_is_refused() -> None:
    """Pairing by `time` holds only with one step per position (control.trigger =
    "ego_position"): a timer-triggered service repeats stamps, and the figures say so."""
    rec = _run(STAMPS, 0.02)
    w, s = rec.samples[100]
    rec.samples.insert(101, (w, {**s, "seq": s["seq"]}))
    with pytest.raises(AssertionError, match="one per position stamp"):
        figures(rec, HEADWAY, STANDSTILL, since=5.0)
