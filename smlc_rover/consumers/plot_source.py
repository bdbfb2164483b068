"""Run columns for `smlc-rover plot`: from an MCAP recording or a `simulate --csv` file."""

from __future__ import annotations

import csv
import struct
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader

from smlc_rover.consumers.columns import last_run, samples_to_columns
from smlc_rover.consumers.schemas import SAMPLE_SCHEMA_NAME
from smlc_rover.settings import ConfigError
from smlc_rover.telemetry.schema import SchemaError, decode_sample
from smlc_rover.world.scenarios import load_lead_csv

LEAD_CSV_COLUMNS = {"t", "x"}  # a lead trajectory (`--lead-csv`) rather than a `simulate --csv` run


class PlotSourceError(ValueError):
    """A file cannot be plotted; the message names the file and what is wrong."""


@dataclass(frozen=True)
class PlotData:
    """Columns ready for `plot_run`, a title, and notes worth telling the user."""

    columns: dict[str, np.ndarray]
    title: str
    notes: tuple[str, ...] = ()


def read_csv_columns(path: Path) -> dict[str, np.ndarray]:
    """The columns of a `simulate --csv` file (empty cells are NaN)."""
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    if len(rows) < 2:
        raise PlotSourceError(f"{path}: no data rows")
    header, body = rows[0], rows[1:]
    if "t" not in header:
        raise PlotSourceError(f"{path}: no 't' column (is it a `simulate --csv` file?)")
    try:
        table = np.array([[float(v) if v else np.nan for v in row] for row in body], dtype=float)
    except ValueError as exc:
        raise PlotSourceError(f"{path}: not a numeric CSV: {exc}") from exc
    if table.shape[1:] != (len(header),):
        raise PlotSourceError(f"{path}: rows do not all have {len(header)} cells")
    return {name: table[:, j] for j, name in enumerate(header)}


def lead_csv_columns(path: Path, t: np.ndarray) -> dict[str, np.ndarray]:
    """A lead CSV (`--lead-csv`: t,x[,v,a]) as the lead's columns, read as the simulator reads it
    (v and a derived when absent)."""
    try:
        table = load_lead_csv(path)
    except ConfigError as exc:
        raise PlotSourceError(str(exc)) from exc
    states = np.array([table.state(float(at)) for at in t], dtype=float)
    return {"t": t, "lead_x": states[:, 0], "lead_v": states[:, 1], "lead_a": states[:, 2]}


def read_mcap_samples(path: Path) -> tuple[dict[str, list[dict[str, Any]]], str | None]:
    """The telemetry samples of a recording per vehicle, in file (log) order, and a note if the
    file is cut short; unknown schema versions are refused.

    The file is read linearly, so a recording cut by a crash or power loss (no summary, no
    footer) still gives every complete chunk before the cut.
    """
    samples: dict[str, list[dict[str, Any]]] = defaultdict(list)
    with path.open("rb") as fh:
        try:
            for schema, channel, message in NonSeekingReader(fh).iter_messages(log_time_order=False):
                if schema is None or schema.name != SAMPLE_SCHEMA_NAME:
                    continue
                try:
                    sample = decode_sample(message.data)
                except SchemaError as exc:
                    raise PlotSourceError(f"{path}: channel {channel.topic}: {exc}") from exc
                samples[sample["vehicle"]].append(sample)
        except (McapError, EOFError, struct.error) as exc:
            why = str(exc) or type(exc).__name__
            if not samples:
                raise PlotSourceError(f"{path}: not a readable MCAP file ({why})") from exc
            return samples, f"{path}: the file ends early ({why}); plotting what comes before"
    return samples, None


def _pick_vehicle(path: Path, per_vehicle: dict[str, list[dict[str, Any]]], vehicle: str | None) -> str:
    """The vehicle to plot: the one asked for, or the only one recorded."""
    found = ", ".join(sorted(per_vehicle)) or "none"
    if vehicle is not None:
        if vehicle not in per_vehicle:
            raise PlotSourceError(f"{path}: no telemetry of vehicle {vehicle!r} (recorded: {found})")
        return vehicle
    if len(per_vehicle) != 1:
        what = "no telemetry samples" if not per_vehicle else f"several vehicles ({found})"
        hint = "" if not per_vehicle else "; choose one with --vehicle"
        raise PlotSourceError(f"{path}: {what}{hint}")
    return next(iter(per_vehicle))


def mcap_plot_data(path: Path, vehicle: str | None) -> PlotData:
    """The last service run of one vehicle in a recording, as plot columns."""
    per_vehicle, cut = read_mcap_samples(path)
    chosen = _pick_vehicle(path, per_vehicle, vehicle)
    samples = per_vehicle[chosen]
    run = last_run(samples)
    notes = [] if cut is None else [cut]
    if len(run) < len(samples):
        notes.append(
            f"{path}: {chosen} restarted during the recording; plotting its last run "
            f"({len(run)} of {len(samples)} samples)"
        )
    return PlotData(samples_to_columns(run), f"{path.name}: {chosen}", tuple(notes))


def load_plot_data(path: str | Path, vehicle: str | None = None) -> PlotData:
    """Plot columns from `path`: `.mcap` (a recording) or `.csv` (`simulate --csv`)."""
    path = Path(path)
    if not path.is_file():
        raise PlotSourceError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix == ".mcap":
        return mcap_plot_data(path, vehicle)
    if suffix == ".csv":
        if vehicle is not None:
            raise PlotSourceError(f"{path}: --vehicle applies to MCAP recordings only")
        columns = read_csv_columns(path)
        if LEAD_CSV_COLUMNS <= columns.keys() and "lead_x" not in columns:
            return PlotData(lead_csv_columns(path, columns["t"]), f"{path.name}: lead trajectory")
        return PlotData(columns, path.name)
    raise PlotSourceError(f"{path}: expected a .mcap recording or a .csv from `simulate --csv`")
