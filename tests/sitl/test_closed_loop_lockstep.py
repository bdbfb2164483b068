"""The core's estimator + spacing + SMLC on MAVLink state in lockstep matches `simulate`.

The client sees only what comes over the wire (LOCAL_POSITION_NED of both systems,
HIGHRES_IMU) and answers each period with one MANUAL_CONTROL; the metrics of that
loop must match the in-process simulation of paper-acc (issue 4, "Done when").
"""

from __future__ import annotations

import math
import time

import numpy as np

from sitl.lockstep_client import LockstepClient, PeriodState
from smlc_rover.core.controller import make_controller
from smlc_rover.core.estimator import KinematicFilter
from smlc_rover.core.types import Measurement
from smlc_rover.sim.closed_loop import simulate
from smlc_rover.sim.config import build_run_config
from smlc_rover.sim.metrics import compute_metrics

COLUMNS = ("t", "e_true", "u", "u_c", "u_n", "gap", "k", "alpha", "q", "saturated")


class SmlcClient:
    """One period: filter the received measurements, spacing errors, SMLC step -> throttle."""

    def __init__(self, config) -> None:
        self.config = config
        self.controller = make_controller(config.controller, config.actuator.u_max)
        self.ego = KinematicFilter(config.estimator.ego)
        self.lead = KinematicFilter(config.estimator.lead)
        self.rows: list[tuple[float, ...]] = []

    def __call__(self, state: PeriodState) -> float:
        dt, spacing = self.config.control_period, self.config.spacing
        assert state.lead is not None
        ego = self.ego.update(Measurement(*state.ego), dt)
        lead = self.lead.update(Measurement(state.lead[0], state.lead[1], math.nan), dt)
        out = self.controller.step(spacing.errors(lead, ego), dt)
        gap = state.lead[0] - state.ego[0]
        self.rows.append(
            (
                state.t,
                spacing.error(gap, state.ego[1]),
                out.u,
                out.u_c,
                out.u_n,
                gap,
                out.k,
                out.alpha,
                out.q,
                float(out.saturated),
            )
        )
        return out.throttle


def test_lockstep_smlc_reaches_the_simulated_paper_acc_metrics(start_sitl) -> None:
    config = build_run_config("paper-acc", [])
    reference = simulate(config)
    expected = compute_metrics(reference.columns, config.duration, reference.wall_s)

    running = start_sitl("clock.lockstep=true", "clock.lockstep_timeout=0", "scenario=paper-acc")
    client = LockstepClient(f"udpout:127.0.0.1:{running.port}")
    smlc = SmlcClient(config)
    try:
        client.connect()
        client.arm_manual()
        start = time.perf_counter()
        client.run(smlc, config.duration)
        wall = time.perf_counter() - start
    finally:
        client.close()
    rows = np.array(smlc.rows)
    got = compute_metrics({c: rows[:, i] for i, c in enumerate(COLUMNS)}, config.duration, wall)

    print(
        "lockstep",
        {k: got[k] for k in ("rms_error_late", "uc_share_late", "realtime_factor")},
        "simulate",
        {k: expected[k] for k in ("rms_error_late", "uc_share_late")},
    )
    assert len(rows) == round(config.duration / config.control_period)
    tolerance = max(0.1 * expected["rms_error_late"], 0.002)
    assert abs(got["rms_error_late"] - expected["rms_error_late"]) <= tolerance, (got, expected)
    assert abs(got["uc_share_late"] - expected["uc_share_late"]) <= 0.05, (got, expected)
    assert not got["collided"] or expected["collided"]
