"""The pictures: regime-aware learning panels, a baseline's panels left out, a lead CSV drawn,
each also made by `smlc-rover plot`, whose report of every panel's lines is checked.

Each test checks what the figure holds (the panels drawn, their lines' finite
points, the shaded regime spans) and reads the PNG back: its size follows the
panel count, and the regime shading is in the pixels.
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
from consumer_helpers import PREFIX, VEHICLE, stamped, wait_for

from smlc_rover.cli import main
from smlc_rover.consumers.columns import samples_to_columns
from smlc_rover.consumers.feed import LiveFeed
from smlc_rover.consumers.plot_source import load_plot_data
from smlc_rover.consumers.plots import PANEL_HEIGHT_IN, PANELS, Drawn, cruise_spans, held, plot_run
from smlc_rover.consumers.record import McapRecorder, record
from smlc_rover.telemetry.zconfig import consumer_config

DPI = 90
STEP_S = 0.01
CRUISE = ((0.0, 10.0), (30.0, 35.0))  # no lead in range: the cruise regime is in charge
CRUISE_TINT = 1 - 0.12 * (1 - np.array([1.0, 0.5, 0.05]))  # tab:orange at 12 % over white


def regime_run(duration: float = 60.0) -> list[dict]:
    """Telemetry of an ACC run switching regimes: each regime's k, alpha and q adapt only while
    it is in charge, and a sample carries those of the regime in charge (what the service sends)."""
    learned = {"follow": [1.0, 3.0, 0.5], "cruise": [0.4, 1.0, 0.2]}
    rate = {"follow": (0.02, 0.05, 0.004), "cruise": (0.01, -0.02, 0.003)}
    samples = []
    for step in range(round(duration / STEP_S)):
        t = step * STEP_S
        regime = "cruise" if any(a <= t < b for a, b in CRUISE) else "follow"
        params = learned[regime]
        for i, slope in enumerate(rate[regime]):
            params[i] += slope * STEP_S
        samples.append(
            stamped(
                {
                    "time": t,
                    "state": "ACTIVE",
                    "regime": regime,
                    "lead_position": 5.0 + 2.0 * t,
                    "lead_speed": 2.0,
                    "lead_accel": 0.0,
                    "ego_position": 2.0 * t,
                    "ego_speed": 2.0,
                    "ego_accel": 0.0,
                    "gap": 5.0,
                    "e": 0.1 * np.sin(t),
                    "e_dot": 0.0,
                    "e_ddot": 0.0,
                    "s": 0.0,
                    "u": 1.0,
                    "u_c": 0.2,
                    "u_n": 0.8,
                    "throttle": 0.1,
                    "saturated": False,
                    "k": params[0],
                    "alpha": params[1],
                    "q": params[2],
                    "step_latency_us": 50.0,
                },
                step,
            )
        )
    return samples


def titles(drawn: tuple[Drawn, ...]) -> list[str]:
    return [d.title for d in drawn]


def picture(path: Path) -> np.ndarray:
    """The PNG's pixels (rows, columns, RGBA in [0, 1])."""
    import matplotlib.image

    return matplotlib.image.imread(path)


def rows_of(image: np.ndarray) -> int:
    """How many panel rows a figure of this height has."""
    return round((image.shape[0] / DPI - 0.5) / PANEL_HEIGHT_IN)


def test_learning_panels_draw_the_regime_in_charge_solid_and_the_idle_one_faint(tmp_path):
    cols = samples_to_columns(regime_run())
    out = tmp_path / "regimes.png"
    drawn = plot_run(cols, out, "ACC run with regime switches")
    assert titles(drawn) == [p.title for p in PANELS]
    t = cols["t"]
    cruise_steps = int(np.sum([(t >= a) & (t < b) for a, b in CRUISE]))
    for panel, spec in zip(drawn[5:], PANELS[5:]):  # k, alpha, q: solid per regime, faint idle
        label = spec.series[0][1]
        assert panel.lines == {
            f"{label} (follow)": len(t) - cruise_steps,
            f"{label} (follow, idle)": cruise_steps - 1000,  # before 1st follow
            f"{label} (cruise)": cruise_steps,
            f"{label} (cruise, idle)": len(t) - cruise_steps,
        }, panel
    assert {d.shaded for d in drawn} == {2}
    assert cruise_spans(t, cols["cruise"]) == [(0.0, 10.0), (30.0, 35.0)]
    image = picture(out)
    assert rows_of(image) == 4
    assert np.any(np.all(np.abs(image[..., :3] - CRUISE_TINT) < 0.02, axis=-1)), "no regime shading"


def test_the_idle_value_is_held_from_the_last_sample_in_charge():
    values = np.array([np.nan, 1.0, np.nan, np.nan, 2.0, np.nan])
    np.testing.assert_array_equal(held(values), [np.nan, 1.0, 1.0, 1.0, 2.0, 2.0])


def test_a_baseline_run_leaves_out_the_panels_it_has_no_data_for(tmp_path, capsys):
    csv = tmp_path / "pid.csv"
    assert (
        main(
            [
                "simulate",
                "--scenario",
                "paper-acc",
                "--controller",
                "pid",
                "--duration",
                "20",
                "--csv",
                str(csv),
            ]
        )
        == 0
    )
    out = tmp_path / "pid.png"
    data = load_plot_data(csv)
    drawn = plot_run(data.columns, out, "paper-acc: pid")
    assert titles(drawn) == [p.title for p in PANELS[:5]]  # no k, alpha, q for a PID
    assert all(d.lines and min(d.lines.values()) == 2000 for d in drawn[:4]), drawn
    assert drawn[4].lines["u"] == 2000 and {d.shaded for d in drawn} == {0}
    assert rows_of(picture(out)) == 3
    capsys.readouterr()
    cli = tmp_path / "cli.png"
    assert main(["plot", str(csv), "--out", str(cli)]) == 0
    assert capsys.readouterr().out.splitlines() == [
        f"wrote {cli} (2000 steps)",
        "  (a) position [m]: lead 2000, ego 2000",
        "  (b) speed [m/s]: lead 2000, ego 2000",
        "  (c) acceleration [m/s²]: lead 2000, ego 2000",
        "  (d) spacing error e [m]: e 2000",
        "  (e) control signals: u 2000, u_c 2000, u_n 2000",
        "  left out (no data): (f) controller gain k, (g) learning rate α, (h) parameter q",
    ]
    assert rows_of(picture(cli)) == 3  # the command's own figure: 5 panels in 3 rows


def test_a_lead_csv_is_plotted_as_the_trajectory_it_is(tmp_path, capsys):
    lead = tmp_path / "lead.csv"
    t = np.arange(0.0, 20.01, 0.1)
    x = 5.0 + t + 0.5 * np.maximum(t - 10.0, 0.0) ** 2  # 1 m/s, then from 10 s +1 m/s^2
    lead.write_text("t,x\n" + "".join(f"{a:.1f},{b:.6f}\n" for a, b in zip(t, x)))
    data = load_plot_data(lead)
    assert data.title == "lead.csv: lead trajectory"
    np.testing.assert_allclose(data.columns["lead_x"], x)
    assert abs(data.columns["lead_v"][50] - 1.0) < 1e-6 and abs(data.columns["lead_v"][-2] - 10.9) < 0.11
    out = tmp_path / "lead.png"
    assert main(["plot", str(lead), "--out", str(out)]) == 0
    assert capsys.readouterr().out.splitlines() == [
        f"wrote {out} (201 steps)",
        "  (a) position [m]: lead 201",
        "  (b) speed [m/s]: lead 201",
        "  (c) acceleration [m/s²]: lead 201",
        "  left out (no data): (d) spacing error e [m], (e) control signals, "
        "(f) controller gain k, (g) learning rate α, (h) parameter q",
    ]
    assert rows_of(picture(out)) == 2  # the command's own figure
    drawn = plot_run(data.columns, out, data.title)
    assert titles(drawn) == [p.title for p in PANELS[:3]]
    assert [d.lines for d in drawn] == [{"lead": 201}] * 3
    assert rows_of(picture(out)) == 2


def test_a_file_with_nothing_to_draw_is_an_error_not_an_empty_figure(tmp_path, capsys):
    empty = tmp_path / "empty.csv"
    empty.write_text("t,k\n0,\n1,\n")
    assert main(["plot", str(empty), "--out", str(tmp_path / "x.png")]) == 2
    assert "no column of the figure's panels has a finite value" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()


def test_a_live_regime_run_recorded_then_plotted_by_the_command_draws_each_regime(
    tmp_path, endpoint, telemetry, capsys
):
    # The run goes out over real Zenoh as the service sends it, is recorded by `record`'s
    # recorder, and `smlc-rover plot` draws the recording.
    feed = LiveFeed(consumer_config([endpoint]), VEHICLE, PREFIX)
    recorder = McapRecorder(tmp_path / "regimes.mcap", PREFIX)
    stop = threading.Event()
    worker = threading.Thread(target=record, args=(feed, recorder, stop))
    worker.start()
    run = regime_run()
    try:
        assert wait_for(lambda: telemetry.matched, timeout=10)
        # 100 samples (1 s of the run) at a time, each batch recorded before the next goes out:
        # a burst far beyond the service's 100 Hz outruns the recorder, and the publisher
        # drops rather than waits (counted as lost in transit, not what this test is about).
        for start in range(0, len(run), 100):
            for sample in run[start : start + 100]:
                assert telemetry.publish_sample(
                    {k: v for k, v in sample.items() if k not in ("schema", "seq", "vehicle")}
                )
            sent = start + 100
            assert wait_for(lambda: recorder.totals()[0] >= sent, timeout=20), (  # noqa: B023
                recorder.totals(),
                dict(recorder.lost),
            )
        assert recorder.totals() == (len(run), 0) and not recorder.lost
    finally:
        stop.set()
        worker.join(10)
    out = tmp_path / "regimes.png"
    assert main(["plot", str(recorder.path), "--out", str(out)]) == 0
    follow, cruise = 4500, 1500  # steps of a 60 s run with cruise in charge for 10 + 5 s
    per_regime = "{0} (follow) 4500, {0} (follow, idle) 500, {0} (cruise) 1500, {0} (cruise, idle) 4500"
    assert capsys.readouterr().out.splitlines() == [
        f"wrote {out} (6000 steps)",
        "  (a) position [m]: lead 6000, ego 6000",
        "  (b) speed [m/s]: lead 6000, ego 6000",
        "  (c) acceleration [m/s²]: lead 6000, ego 6000",
        f"  (d) spacing error e [m]: e {follow}",  # a speed error in cruise: left out
        "  (e) control signals: u 6000, u_c 6000, u_n 6000",
        "  (f) controller gain k: " + per_regime.format("k"),  # idle follow: none before 10 s
        "  (g) learning rate α: " + per_regime.format("α"),
        "  (h) parameter q: " + per_regime.format("q"),
        "  shaded: 2 span(s) with the cruise regime in charge",
    ]
    assert follow + cruise == len(run)
    image = picture(out)
    assert rows_of(image) == 4
    assert np.any(np.all(np.abs(image[..., :3] - CRUISE_TINT) < 0.02, axis=-1)), "no shading"
