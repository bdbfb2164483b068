"""Figures of an ArduPilot run judged by the truth, beside what the service believed.

The true spacing error comes from the truth channel alone (e = gap - d0 - h v, on the
scenario's clock). The service's believed spacing error (the same formula on its sampled
gap and speed, whatever its regime: in cruise its `e` is a speed error) is compared with
the true error at the
moment its sample arrived here (wall clock, interpolated in the truth): the sample left
the service a few ms earlier (its telemetry worker polls every 5 ms), and while following
the true error moves by (v_lead - v - h a) dt, micrometres in that time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from rig import Recorder


@dataclass(frozen=True)
class RunFigures:
    """True and believed spacing errors [m] after `since` s of scenario time, and effort."""

    true_rms: float
    believed_rms: float
    belief_vs_truth_rms: float
    true_mean: float
    min_gap: float
    uc_share: float
    mean_abs_dthrottle: float
    active_samples: int
    first_active_wall: float | None

    def line(self) -> str:
        """The figures as one log line."""
        return ", ".join(
            f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in self.__dict__.items()
        )


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x * x))) if len(x) else float("nan")


def figures(rec: Recorder, headway: float, standstill: float, since: float) -> RunFigures:
    """The run's figures from `since` s of scenario time to the end of the truth."""
    truth = sorted(rec.truth, key=lambda r: r["wall_time"])
    t = np.array([r["time"] for r in truth])
    wall = np.array([r["wall_time"] for r in truth])
    e_true = np.array([r["gap"] - standstill - headway * r["ego_speed"] for r in truth])
    gap = np.array([r["gap"] for r in truth])
    late = t >= since
    active = [
        (w, s)
        for w, s in rec.samples
        if s["state"] == "ACTIVE" and s.get("e") is not None and s.get("gap") is not None
    ]
    arrival = np.array([w for w, _ in active])
    in_truth = (arrival >= wall[0]) & (arrival <= wall[-1]) if len(truth) else arrival < 0
    at = np.interp(arrival, wall, t) if len(truth) else arrival
    keep = in_truth & (at >= since)
    believed = np.array([s["gap"] - standstill - headway * s["ego_speed"] for _, s in active])[keep]
    true_then = np.interp(arrival[keep], wall, e_true) if len(truth) else believed
    uc = np.abs([s["u_c"] for _, s in active])[keep]
    un = np.abs([s["u_n"] for _, s in active])[keep]
    throttle = np.array([s["throttle"] for _, s in active])[keep]
    firsts = [
        e["wall_time"] for e in rec.events if e.get("kind") == "transition" and e.get("to_state") == "ACTIVE"
    ]
    share = float(uc.mean() / (uc.mean() + un.mean())) if len(uc) else float("nan")
    return RunFigures(
        true_rms=_rms(e_true[late]),
        believed_rms=_rms(believed),
        belief_vs_truth_rms=_rms(believed - true_then),
        true_mean=float(e_true[late].mean()) if late.any() else float("nan"),
        min_gap=float(gap[t > 0].min()) if (t > 0).any() else float("nan"),
        uc_share=share,
        mean_abs_dthrottle=float(np.mean(np.abs(np.diff(throttle)))) if len(throttle) > 1 else float("nan"),
        active_samples=int(keep.sum()),
        first_active_wall=min(firsts) if firsts else None,
    )


def first_healthy_wall(rec: Recorder, flags: int, healthy_states: tuple[int, ...]) -> float | None:
    """When ArduPilot first reported its EKF with all `flags` and a healthy system status."""
    return next((w for w, f, s in rec.health if f & flags == flags and s in healthy_states), None)
