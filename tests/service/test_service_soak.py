"""`smlc-rover soak`: the rig in lockstep on the periodic scenario, streamed into a report whose
checks (k and alpha below their caps, no collision, memory bounds) fail when they should."""

import json
import math
import subprocess
import sys

import numpy as np

from smlc_rover.rig.soak import SoakLimits, SoakStats, memory_verdict
from smlc_rover.world.scenarios import SCENARIOS, integrate_acceleration

ROW_KEYS = {
    "from_s",
    "to_s",
    "samples",
    "k_min",
    "k_max",
    "alpha_min",
    "alpha_max",
    "q_min",
    "q_max",
    "e_true_rms",
    "e_true_max",
    "min_true_gap",
    "min_gap",
    "collisions",
    "saturated_share",
    "failsafe_entries",
    "missed_periods",
    "periods_without_sample",
    "rss_rig_mb",
    "rss_sitl_mb",
    "backlog_max",
    "wall_s",
    "realtime_factor",
}


def _soak(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "smlc_rover.cli", "soak", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_a_one_minute_soak_reports_every_interval_and_holds_its_bounds():
    proc = _soak("--minutes", "1", "--interval", "20", "--json")
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert report["ok"] and report["failures"] == [] and report["scenario"] == "soak"
    rows = report["rows"]
    assert [(r["from_s"], r["to_s"]) for r in rows] == [(0, 20), (20, 40), (40, 60)]
    assert all(ROW_KEYS <= set(r) for r in rows)
    t = report["totals"]
    # Lockstep: every period stepped, its sample received or counted as dropped by the service
    # (a full queue on a loaded machine); the truth (10 Hz, dropped under congestion) arrives.
    assert t["samples"] + t["telemetry_dropped"] == t["expected_samples"] == 6001
    assert t["periods_without_sample"] <= t["telemetry_dropped"]
    assert t["truth_expected"] == 601 and t["truth_records"] >= 0.9 * 601
    assert t["k_first"] == 5.0 and t["alpha_first"] == 10.0  # the headway preset's k0, alpha0
    assert 5.0 <= t["k_max"] < t["k_cap"] == 20.0 and 10.0 <= t["alpha_max"] < t["alpha_cap"]
    assert 0.0 <= t["q_min"] <= t["q_max"] <= 1.0
    follow = t["by_regime"]["follow"]  # the regime in charge behind a lead within range
    assert follow["k_min"] == 5.0 and follow["k_max"] < report["limits"]["k_cap"]
    assert t["collisions"] == 0 and 0.5 < t["min_true_gap"] < 1.5  # the 1 m standstill gap
    assert t["e_true_max"] < 0.1 and t["failsafe_entries"] == 0
    for name in ("rss_rig", "rss_sitl"):
        assert 10 < t[f"{name}_peak_mb"] < 400
        assert report["memory"][name]["growth_mb"] is not None
    assert t["realtime_factor"] > 1 and all(r["wall_s"] > 0 for r in rows)
    assert set(report["machine"]) >= {"cpu", "cores", "python"}
    assert proc.stderr.count("\n") >= 1 + len(rows)  # a progress row per interval


def test_a_cap_reached_and_a_memory_bound_broken_fail_the_soak_naming_the_bounds():
    # k_max = k0: k is at its cap from the first step; no process fits in 1 MB.
    proc = _soak("--minutes", "0.2", "--set", "controller.smlc.k_max=5", "--memory-max", "1")
    assert proc.returncode == 1, proc.stderr
    assert "FAILED" in proc.stdout
    assert "k of the follow regime reached 5: the bound is its cap controller.smlc.k_max = 5" in proc.stderr
    assert "alpha_max" not in proc.stderr  # alpha stayed below its caps, as did cruise's k
    assert proc.stderr.count("memory_max_mb = 1 MB") == 2  # the rig's and the SITL's


def test_a_bad_setting_is_a_message_before_anything_starts():
    proc = _soak("--minutes", "1", "--set", "controller.smlc.k_max=1e400")
    assert proc.returncode == 2 and "k_max" in proc.stderr and "Traceback" not in proc.stderr
    proc = _soak("--hours", "0")
    assert proc.returncode == 2 and "--hours/--minutes" in proc.stderr


def test_memory_growth_beyond_the_bound_fails_and_within_it_passes():
    stats = SoakStats(duration=120.0, interval=60.0, dt=0.01, headway=1.0, standstill=1.0)
    for t, rig, sitl in ((1.0, 60.0, 50.0), (59.0, 61.0, 50.0), (61.0, 62.0, 50.5), (119.0, 70.5, 51.0)):
        stats.latest_time = t
        stats.add_memory(rig, sitl)
    windows = stats.memory_windows()
    assert windows["rss_rig"] == {"first_mb": 61.0, "last_mb": 70.5, "growth_mb": 9.5}
    failures = memory_verdict(windows, {"rss_rig": 70.5, "rss_sitl": 51.0}, SoakLimits(8.0, 400.0))
    assert len(failures) == 1 and "grew by 9.5 MB" in failures[0]
    assert "memory_growth_mb = 8 MB" in failures[0] and "rig" in failures[0]
    assert memory_verdict(windows, {"rss_rig": 70.5, "rss_sitl": 51.0}, SoakLimits(10.0)) == []


def test_each_row_keeps_the_largest_backlog_one_drain_took_in_its_interval():
    stats = SoakStats(duration=120.0, interval=60.0, dt=0.01, headway=1.0, standstill=1.0)
    for t, items in ((1.0, 250), (30.0, 5600), (59.0, 300), (61.0, 120), (119.0, 240)):
        stats.latest_time = t
        stats.add_backlog(items)
    assert [row["backlog_max"] for row in stats.rows()] == [5600, 240]


def test_a_true_gap_reaching_zero_counts_one_collision_per_contact():
    stats = SoakStats(duration=10.0, interval=10.0, dt=0.01, headway=1.0, standstill=1.0)
    for t, gap in enumerate((2.0, 0.5, 0.0, -0.1, 0.3, -0.2, 1.0)):
        stats.add_truth(float(t), gap, 0.0)
    row = stats.rows()[0]
    assert row["collisions"] == 2 and row["min_true_gap"] == -0.2
    assert math.isclose(row["e_true_max"], 1.2)  # gap - d0 - h v at the deepest contact


def test_the_soak_lead_repeats_its_cycle_exactly_for_any_duration():
    lead = SCENARIOS["soak"].make_lead()
    reference = integrate_acceleration(lambda t: lead.state(t)[2], 1.0, 0.0, 200.0, dt=0.0005)
    for t in np.arange(0.0, 200.0, 0.37):
        assert np.allclose(lead.state(t), reference.state(t), atol=1e-6)
    day = 86_400.0
    assert lead.state(day)[0] == 1.0 + day / lead.period * lead.distance  # at rest, whole cycles
    speeds = [lead.state(t)[1] for t in np.arange(day, day + lead.period, 0.05)]
    assert min(speeds) == 0.0 and max(speeds) < 2.0  # below the service's cruise.set_speed
