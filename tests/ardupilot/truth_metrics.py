"""Figures of an ArduPilot run judged by the truth, beside what the service believed.

The true spacing error comes from the truth channel alone (e = gap - d0 - h v, on the
scenario's clock). The service's believed spacing error (the same formula on its sampled
gap and speed, whatever its regime: in cruise its `e` is a speed error) is compared with
the true error at the instant of the step that computed it, on the vehicle's clock:

- A sample's `time` is the vehicle's stamp of the state its step used (service.loop
  `sample_fields`: the ego track's last LOCAL_POSITION_NED time_boot_ms). With the rigs'
  `control.trigger = "ego_position"` each ACTIVE step runs when a new position arrives,
  1-6 ms after its stamp, and the service predicts both estimates to the step's instant
  on that clock (service.alignment). `figures` checks the premise: one step per stamp.
- The truth's `physics_time` is that clock: ArduPilot runs on the physics time of
  smlc-sitl's JSON backend (its time_boot_ms agrees within a few ms, docs/ardupilot.md)
  and our SITL stamps time_boot_ms from its simulation time. The truth is interpolated
  there, as smlc_rover.consumers.truth_score pairs a recording.

Neither the wall clock nor the sample's arrival here enters. The arrival trails the step
by up to the telemetry worker's timer (`telemetry.publish_interval_s`, 20 ms) plus Zenoh
and this process's scheduling, more under load: pairing by it put that delay, times
(v_lead - v - h a), into belief_vs_truth_rms (measured on the same records: +0.00006 m
at 20 ms, +0.0003 m at 100 ms, on 0.0049 m). Mapping `time` to the wall clock through the
fastest sample's offset would assume the vehicle clock runs at rate 1; it is paced to the
wall only on average (ArduPilot ran at 0.99994-0.99997 here; a loaded real-time SITL falls
behind, catches up, and beyond sitl.clock.RESYNC_LAG drops the backlog).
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
    truth = sorted(rec.truth, key=lambda r: r["seq"])
    clock = np.array([r["physics_time"] for r in truth])
    assert np.all(np.diff(clock) > 0), "the truth's physics time went back: the physics restarted"
    t = np.array([r["time"] for r in truth])
    e_true = np.array([r["gap"] - standstill - headway * r["ego_speed"] for r in truth])
    gap = np.array([r["gap"] for r in truth])
    late = t >= since
    active = [
        s
        for _, s in sorted(rec.samples, key=lambda ws: ws[1]["seq"])
        if s["state"] == "ACTIVE" and s.get("e") is not None and s.get("gap") is not None
    ]
    stamp = np.array([s["time"] for s in active], dtype=float)
    assert np.all(np.diff(stamp) > 0), "ACTIVE samples not one per position stamp: pairing by `time` is off"
    in_truth = (stamp >= clock[0]) & (stamp <= clock[-1]) if len(truth) else stamp < -np.inf
    at = np.interp(stamp, clock, t) if len(truth) else stamp
    keep = in_truth & (at >= since)
    believed = np.array([s["gap"] - standstill - headway * s["ego_speed"] for s in active])[keep]
    true_then = np.interp(stamp[keep], clock, e_true) if len(truth) else believed
    uc = np.abs([s["u_c"] for s in active])[keep]
    un = np.abs([s["u_n"] for s in active])[keep]
    throttle = np.array([s["throttle"] for s in active])[keep]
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
