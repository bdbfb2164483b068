"""The paper's figure panels from run columns (computation lives elsewhere; this only draws).

A panel whose columns hold no finite value is left out, not drawn blank: k, alpha
and q of a baseline (PID) run, everything but the lead's panels of a lead
trajectory. With a regime column (`cruise`: 1 where the cruise regime was in
charge, 0 in follow, as telemetry gives it) the spans of cruise are shaded on
every panel and the learning parameters are drawn per regime: solid while that
regime's controller is in charge, faint at its held value while it is idle (only
the regime in charge learns), so a switch no longer reads as chatter.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REGIME_COLUMN = "cruise"
REGIMES = ("follow", "cruise")
IDLE_ALPHA = 0.3  # opacity of an idle regime's held parameter
SHADE = {"color": "tab:orange", "alpha": 0.12, "linewidth": 0}  # cruise in charge
PANEL_HEIGHT_IN = 2.75


@dataclass(frozen=True, slots=True)
class Panel:
    """A panel: its title, (column, label) series, and whether they are drawn per regime."""

    title: str
    series: tuple[tuple[str, str], ...]
    per_regime: bool = False


PANELS = (
    Panel("(a) position [m]", (("lead_x", "lead"), ("ego_x", "ego"))),
    Panel("(b) speed [m/s]", (("lead_v", "lead"), ("ego_v", "ego"))),
    Panel("(c) acceleration [m/s²]", (("lead_a", "lead"), ("ego_a", "ego"))),
    Panel("(d) spacing error e [m]", (("e", "e"),)),
    Panel("(e) control signals", (("u", "u"), ("u_c", "u_c"), ("u_n", "u_n"))),
    Panel("(f) controller gain k", (("k", "k"),), per_regime=True),
    Panel("(g) learning rate α", (("alpha", "α"),), per_regime=True),
    Panel("(h) parameter q", (("q", "q"),), per_regime=True),
)


class NothingToPlot(ValueError):
    """No panel has a finite value to draw."""


@dataclass(frozen=True, slots=True)
class Drawn:
    """What a panel shows: its title, finite points per line label, and cruise spans shaded."""

    title: str
    lines: dict[str, int]
    shaded: int


def _has_data(cols: Mapping[str, np.ndarray], column: str) -> bool:
    """Whether `column` exists and holds at least one finite value."""
    return column in cols and bool(np.any(np.isfinite(cols[column])))


def _column(cols: Mapping[str, np.ndarray], column: str) -> str:
    """`column`, or the true spacing error when the run has it (the demo computes it)."""
    return "e_true" if column == "e" and "e_true" in cols else column


def cruise_spans(t: np.ndarray, cruise: np.ndarray) -> list[tuple[float, float]]:
    """(start, end) times of each run of samples with the cruise regime in charge."""
    on = np.concatenate(([0], (np.nan_to_num(cruise) > 0.5).astype(int), [0]))
    edges = np.flatnonzero(np.diff(on))
    return [(float(t[a]), float(t[min(b, len(t) - 1)])) for a, b in zip(edges[::2], edges[1::2])]


def held(values: np.ndarray) -> np.ndarray:
    """`values` with each NaN replaced by the last finite value before it (NaN before any)."""
    index = np.where(np.isfinite(values), np.arange(len(values)), 0)
    np.maximum.accumulate(index, out=index)
    return values[index]


def _draw_per_regime(
    ax, t: np.ndarray, y: np.ndarray, label: str, cruise: np.ndarray, lines: dict[str, int]
) -> None:
    """Each regime's values solid while in charge, then faint at their held value while idle."""
    for colour, (regime, in_charge) in enumerate(zip(REGIMES, (~cruise, cruise))):
        active = np.where(in_charge, y, np.nan)
        if not np.any(np.isfinite(active)):
            continue
        ax.plot(t, active, color=f"C{colour}", linewidth=1.2, label=f"{label} ({regime})")
        idle = np.where(in_charge, np.nan, held(active))
        ax.plot(
            t,
            idle,
            color=f"C{colour}",
            linewidth=1.0,
            alpha=IDLE_ALPHA,
            linestyle="--",
            label=f"{label} ({regime}, idle)",
        )
        lines[f"{label} ({regime})"] = int(np.sum(np.isfinite(active)))
        lines[f"{label} ({regime}, idle)"] = int(np.sum(np.isfinite(idle)))


def plot_run(cols: Mapping[str, np.ndarray], path: str | Path, title: str) -> tuple[Drawn, ...]:
    """Write the panels of the paper's Fig. 5 that have data to a PNG; return what they show.

    Position, speed, acceleration (lead and ego), spacing error, control signals
    (u, u_c, u_n), and the adaptation of k, alpha and q. NothingToPlot if none has data.
    """
    shown = [p for p in PANELS if any(_has_data(cols, _column(cols, c)) for c, _ in p.series)]
    if not shown:
        raise NothingToPlot(f"{title}: no column of the figure's panels has a finite value")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = cols["t"]
    regimes = _has_data(cols, REGIME_COLUMN)
    cruise = np.nan_to_num(cols[REGIME_COLUMN]) > 0.5 if regimes else np.zeros(len(t), bool)
    spans = cruise_spans(t, cruise) if regimes else []
    rows = (len(shown) + 1) // 2
    fig, axes = plt.subplots(rows, 2, figsize=(12, PANEL_HEIGHT_IN * rows + 0.5), sharex=True, squeeze=False)
    drawn = []
    for ax, panel in zip(axes.flat, shown):
        lines: dict[str, int] = {}
        for start, end in spans:
            ax.axvspan(start, end, **SHADE)
        for column, label in panel.series:
            key = _column(cols, column)
            if not _has_data(cols, key):
                continue
            if panel.per_regime and regimes:
                _draw_per_regime(ax, t, cols[key], label, cruise, lines)
            else:
                ax.plot(t, cols[key], label=label, linewidth=1.2)
                lines[label] = int(np.sum(np.isfinite(cols[key])))
        ax.set_title(panel.title, fontsize=10, loc="left")
        ax.ticklabel_format(axis="y", useOffset=False)  # an offset label would sit on the title
        ax.grid(True, alpha=0.3)
        if len(lines) > 1:
            ax.legend(fontsize=8, loc="best")
        drawn.append(Drawn(panel.title, lines, len(spans)))
    for ax in axes.flat[len(shown) :]:
        ax.remove()
    for ax in axes.flat[max(0, len(shown) - 2) : len(shown)]:
        ax.set_xlabel("time [s]")
        ax.xaxis.set_tick_params(labelbottom=True)
    if spans:
        title += " (shaded: cruise regime in charge)"
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return tuple(drawn)
