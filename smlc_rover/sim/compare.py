"""The comparison matrix of the README: every controller on the nominal and perturbed runs."""

from __future__ import annotations

from dataclasses import dataclass

from smlc_rover.sim.closed_loop import simulate
from smlc_rover.sim.config import build_run_config
from smlc_rover.sim.metrics import compute_metrics


@dataclass(frozen=True)
class Case:
    """One row of the table: a scenario with optional overrides, under a short label."""

    label: str
    scenario: str
    overrides: tuple[str, ...] = ()


CASES = (
    Case("paper-acc", "paper-acc"),
    Case("paper-acc, mass x2", "paper-acc", ("vehicle.mass=18",)),
    Case("paper-acc, tau x3", "paper-acc", ("vehicle.tau=0.3",)),
    Case("paper-noise", "paper-noise"),
    Case("stop-and-go", "stop-and-go"),
    Case("lead-braking", "lead-braking"),
    Case("cut-in", "cut-in"),
)
CONTROLLERS = ("smlc", "pid", "smc")
FIGURES = ("rms_error_late", "max_abs_error_late", "control_effort", "collided")


def run_matrix() -> list[dict]:
    """Metrics of every (case, controller) pair, in table order."""
    rows = []
    for case in CASES:
        for kind in CONTROLLERS:
            config = build_run_config(case.scenario, [*case.overrides, f"controller.kind={kind}"])
            record = simulate(config)
            metrics = compute_metrics(record.columns, config.duration, record.wall_s)
            row = {"case": case.label, "controller": kind, **{k: metrics[k] for k in FIGURES}}
            if config.spacing.headway == 0 and config.spacing.standstill == 0:
                row["collided"] = None  # the paper's h = d0 = 0: the "gap" is just e
            rows.append(row)
    return rows


def markdown_table(rows: list[dict]) -> str:
    """The rows as a Markdown table (errors in m, effort in mean u^2)."""
    lines = [
        "| run | controller | rms_error_late [m] | max_abs_error_late [m] | control_effort | collided |",
        "|---|---|---:|---:|---:|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['case']} | {r['controller']} | {r['rms_error_late']:.4f} | "
            f"{r['max_abs_error_late']:.4f} | {r['control_effort']:.3g} | "
            f"{_yes_no(r['collided'])} |"
        )
    return "\n".join(lines)


def _yes_no(flag: bool | None) -> str:
    return "n/a" if flag is None else ("yes" if flag else "no")
