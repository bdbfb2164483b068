"""The paper's figure panels from run columns (computation lives elsewhere; this only draws)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np


def plot_run(cols: Mapping[str, np.ndarray], path: str | Path, title: str) -> None:
    """Write the eight panels of the paper's Fig. 5 (vehicle) to a PNG file.

    Position, speed, acceleration (lead and ego), spacing error, control signals
    (u, u_c, u_n), and the adaptation of k, alpha and q.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = cols["t"]
    fig, axes = plt.subplots(4, 2, figsize=(12, 11), sharex=True)
    panels = [
        ("(a) position [m]", [("lead_x", "lead"), ("ego_x", "ego")]),
        ("(b) speed [m/s]", [("lead_v", "lead"), ("ego_v", "ego")]),
        ("(c) acceleration [m/s²]", [("lead_a", "lead"), ("ego_a", "ego")]),
        ("(d) spacing error e [m]", [("e_true" if "e_true" in cols else "e", "e")]),
        ("(e) control signals", [("u", "u"), ("u_c", "u_c"), ("u_n", "u_n")]),
        ("(f) controller gain k", [("k", "k")]),
        ("(g) learning rate α", [("alpha", "α")]),
        ("(h) parameter q", [("q", "q")]),
    ]
    for ax, (label, series) in zip(axes.flat, panels):
        for key, name in series:
            if key in cols and np.any(np.isfinite(cols[key])):
                ax.plot(t, cols[key], label=name, linewidth=1.2)
        ax.set_title(label, fontsize=10, loc="left")
        ax.grid(True, alpha=0.3)
        if len(series) > 1:
            ax.legend(fontsize=8, loc="best")
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
