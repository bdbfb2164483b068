"""Writing run records: the per-step CSV of `simulate --csv`."""

from __future__ import annotations

import csv
from collections.abc import Mapping
from pathlib import Path

import numpy as np


def write_csv(cols: Mapping[str, np.ndarray], path: str | Path) -> None:
    """One row per control step, one column per signal (NaN written as empty)."""
    names = list(cols)
    with Path(path).open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(names)
        for row in zip(*(cols[n].tolist() for n in names)):
            writer.writerow("" if v != v else f"{v:.9g}" for v in row)
