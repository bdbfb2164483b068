"""`smlc-rover plot`: the paper's panels from a `simulate --csv` file and from an MCAP recording."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from consumer_helpers import VEHICLE, full_sample, samples_from_columns, stamped
from mcap.writer import Writer

from smlc_rover.cli import main
from smlc_rover.consumers.columns import TELEMETRY_TO_COLUMN, samples_to_columns
from smlc_rover.consumers.feed import Batch
from smlc_rover.consumers.plot_source import load_plot_data, read_csv_columns
from smlc_rover.consumers.record import McapRecorder
from smlc_rover.consumers.schemas import SAMPLE_SCHEMA_NAME
from smlc_rover.telemetry.schema import encode

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def sim_csv(tmp_path_factory) -> Path:
    """paper-acc for 30 s as `simulate --csv` writes it."""
    path = tmp_path_factory.mktemp("sim") / "paper-acc.csv"
    assert main(["simulate", "--scenario", "paper-acc", "--duration", "30", "--csv", str(path)]) == 0
    return path


def write_recording(path: Path, samples: list[dict]) -> Path:
    """An MCAP file as `record` writes it, holding `samples` (with their headers)."""
    recorder = McapRecorder(path, "smlc")
    recorder.write(Batch(time.time_ns(), samples, [], frozenset()))
    recorder.close()
    return path


def assert_png(path: Path) -> None:
    assert path.read_bytes()[:8] == PNG_MAGIC and path.stat().st_size > 20_000


def test_plot_from_a_simulate_csv(sim_csv, tmp_path, capsys):
    out = tmp_path / "csv.png"
    assert main(["plot", str(sim_csv), "--out", str(out)]) == 0
    assert_png(out)
    assert f"wrote {out} (3000 steps)" in capsys.readouterr().out


def test_recording_gives_the_csv_columns_and_a_png(sim_csv, tmp_path):
    cols = read_csv_columns(sim_csv)
    samples = [stamped(body, seq) for seq, body in enumerate(samples_from_columns(cols))]
    recording = write_recording(tmp_path / "run.mcap", samples)
    data = load_plot_data(recording)
    assert data.title == f"run.mcap: {VEHICLE}" and data.notes == ()
    for column in TELEMETRY_TO_COLUMN.values():
        np.testing.assert_array_equal(data.columns[column], cols[column], err_msg=column)
    late = data.columns["t"] > 10  # the hand-over the plot shows: u_n carries the control late
    u_c, u_n = np.abs(data.columns["u_c"][late]), np.abs(data.columns["u_n"][late])
    assert np.mean(u_c / (u_c + u_n)) < 0.3
    out = tmp_path / "mcap.png"
    assert main(["plot", str(recording), "--out", str(out)]) == 0
    assert_png(out)


def test_plot_refuses_an_unknown_schema_version(tmp_path, capsys):
    path = tmp_path / "future.mcap"
    with path.open("wb") as fh:
        writer = Writer(fh)
        writer.start()
        schema = writer.register_schema(SAMPLE_SCHEMA_NAME, "jsonschema", b"{}")
        channel = writer.register_channel("smlc/rover1/v1/telemetry", "json", schema)
        writer.add_message(
            channel, log_time=1, publish_time=1, data=encode(stamped(full_sample(), 0) | {"schema": "v9"})
        )
        writer.finish()
    assert main(["plot", str(path), "--out", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert "channel smlc/rover1/v1/telemetry: unknown telemetry schema 'v9' (known: v1)" in err
    assert not (tmp_path / "x.png").exists()


def test_plot_asks_which_vehicle_and_plots_the_last_run(tmp_path, capsys):
    runs = [stamped(full_sample(i), i, "a") for i in (0, 1, 2, 0, 1)]  # a restart after seq 2
    path = write_recording(tmp_path / "fleet.mcap", [*runs, stamped(full_sample(), 0, "b")])
    out = tmp_path / "a.png"
    assert main(["plot", str(path), "--out", str(out)]) == 2
    assert "several vehicles (a, b); choose one with --vehicle" in capsys.readouterr().err
    assert main(["plot", str(path), "--out", str(out), "--vehicle", "c"]) == 2
    assert "no telemetry of vehicle 'c' (recorded: a, b)" in capsys.readouterr().err
    data = load_plot_data(path, "a")
    assert data.columns["t"].tolist() == [full_sample(i)["time"] for i in (0, 1)]
    assert data.notes == (
        f"{path}: a restarted during the recording; plotting its last run (2 of 5 samples)",
    )


def test_plot_names_what_is_wrong_with_its_input(tmp_path, capsys):
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    no_t = tmp_path / "no_t.csv"
    no_t.write_text("x,y\n1,2\n")
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(b"\x89MCAP0\r\n garbage")
    cases = {
        text: "expected a .mcap recording or a .csv",
        tmp_path / "none.csv": "no such file",
        no_t: "no 't' column",
        broken: "not a readable MCAP file",
    }
    for path, message in cases.items():
        assert main(["plot", str(path), "--out", str(tmp_path / "x.png")]) == 2, path
        assert message in capsys.readouterr().err


def test_cruise_samples_keep_the_speed_error_out_of_the_spacing_panel():
    follow, cruise = full_sample(1), full_sample(2)
    follow["regime"], cruise["regime"] = "follow", "cruise"
    cols = samples_to_columns([follow, cruise, {**follow, "gap": None}])
    assert cols["e"][0] == follow["e"] and np.isnan(cols["e"][1]) and np.isnan(cols["s"][1])
    assert cols["ego_v"][1] == cruise["ego_speed"] and np.isnan(cols["gap"][2])
    assert cols["saturated"].tolist() == [1.0, 0.0, 1.0]


def test_a_recording_cut_short_still_plots_its_complete_chunks(tmp_path, capsys):
    whole = write_recording(
        tmp_path / "whole.mcap", [stamped(full_sample(i), i) for i in range(2000)]
    )  # several chunks
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(whole.read_bytes()[: whole.stat().st_size * 3 // 4])  # power lost mid-write
    data = load_plot_data(cut)
    assert 0 < len(data.columns["t"]) < 2000
    assert data.columns["t"].tolist() == [full_sample(i)["time"] for i in range(len(data.columns["t"]))]
    assert data.notes[0].startswith(f"{cut}: the file ends early")
    out = tmp_path / "cut.png"
    assert main(["plot", str(cut), "--out", str(out)]) == 0
    assert "the file ends early" in capsys.readouterr().err
    assert_png(out)
