"""`smlc-rover watch`: plain lines when stdout is not a terminal (real Zenoh on loopback), the screen."""

from __future__ import annotations

import io
import signal
import threading

from consumer_helpers import (
    PREFIX,
    VEHICLE,
    Cli,
    Publisher,
    consumer_config_file,
    free_endpoint,
    full_sample,
    stamped,
    wait_for,
)
from link_cut import CuttableLink
from telemetry_helpers import drive, start_run

from smlc_rover.consumers.dashboard import Dashboard
from smlc_rover.consumers.feed import Batch
from smlc_rover.consumers.sparkline import BARS
from smlc_rover.consumers.watch import Watch
from smlc_rover.telemetry.history import PublisherHistory

SECOND = 1_000_000_000


def values(line: str) -> dict[str, str]:
    """The key=value pairs of a plain dashboard line."""
    return dict(token.split("=", 1) for token in line.split() if "=" in token)


STEP_S = 0.002  # the test vehicle's clock advances 2 ms a sample: it publishes at 500 Hz


def test_plain_lines_follow_a_vehicle_coming_and_going(telemetry, zconf):
    with (
        Cli("watch", "--zenoh-config", zconf, "--prefix", PREFIX, "--interval", "0.2") as cli,
        Publisher(telemetry, step_s=STEP_S) as publisher,
    ):
        cli.wait_line(lambda line: line == f"{VEHICLE} online", timeout=30)
        assert wait_for(lambda: telemetry.matched, timeout=10)
        telemetry.publish_event(
            {
                "kind": "transition",
                "time": 0.0,
                "from_state": "STANDBY",
                "to_state": "ACTIVE",
                "reason": "armed in MANUAL",
            }
        )
        publisher.start()
        cli.wait_line(lambda line: line == f"{VEHICLE} STANDBY -> ACTIVE: armed in MANUAL", 10)
        first = cli.wait_line(lambda line: line.startswith(f"{VEHICLE} FAILSAFE cruise t="), 10)
        line = cli.wait_line(lambda line: line.startswith(f"{VEHICLE} FAILSAFE cruise t="), 10)
        publisher.stop()
        telemetry.close()
        cli.wait_line(lambda line: line == f"{VEHICLE} offline", timeout=10)
        cli.proc.send_signal(signal.SIGINT)
        status, _, stderr = cli.finish(timeout=10)
    assert status == 0, stderr
    shown = values(line)
    step = round(float(shown["t"]) / STEP_S)
    sent = publisher.sample(step)
    assert shown["gap"] == f"{sent['gap']:.3f}" and shown["speed"] == f"{sent['ego_speed']:.3f}"
    assert shown["e"] == f"{sent['e']:+.4f}" and shown["throttle"] == f"{sent['throttle']:+.3f}"
    assert (shown["u_c"], shown["u_n"]) == (f"{sent['u_c']:+.3f}", f"{sent['u_n']:+.3f}")
    assert (shown["k"], shown["alpha"], shown["q"]) == (
        f"{sent['k']:.3f}",
        f"{sent['alpha']:.3f}",
        f"{sent['q']:.3f}",
    )
    assert shown["latency_us"] == f"{sent['step_latency_us']:.0f}" and shown["missed"] == "0"
    assert shown["rate"] == "500.0/s"  # every sample, 500 per second of the vehicle's clock
    assert line.endswith(" online") and float(values(first)["t"]) < float(shown["t"])


def test_once_exits_after_the_first_values_or_fails_without_any(telemetry, zconf):
    with (
        Cli("watch", "--zenoh-config", zconf, "--prefix", PREFIX, "--once", "--interval", "0.1") as cli,
        Publisher(telemetry, step_s=STEP_S) as publisher,
    ):
        assert wait_for(lambda: telemetry.matched, timeout=30)
        publisher.start()
        status, lines, stderr = cli.finish(timeout=10)
    assert status == 0, stderr
    shown = [values(line) for line in lines if line.startswith(f"{VEHICLE} FAILSAFE cruise t=")]
    assert len(shown) == 1, lines
    assert shown[0]["rate"] == "500.0/s"

    with Cli("watch", "--zenoh-config", zconf, "--prefix", "nobody", "--once", "--duration", "0.5") as cli:
        status, lines, stderr = cli.finish(timeout=30)
    assert status == 1 and lines == [] and "no telemetry received" in stderr


def test_once_joining_late_shows_the_vehicles_rate_not_its_history_burst(telemetry, zconf):
    # A vehicle at 100 Hz has run 6 s before watch starts: watch joins with its cache (500
    # samples, 5 s) in a burst, then live samples at 100 Hz of the vehicle's clock.
    drive(telemetry, 0, 600)
    with Publisher(telemetry, step_s=0.01, first=600, period=0.01) as live:
        live.start()
        with Cli("watch", "--zenoh-config", zconf, "--prefix", PREFIX, "--once", "--interval", "0.1") as cli:
            status, lines, stderr = cli.finish(timeout=30)
    assert status == 0, stderr
    shown = [values(line) for line in lines if line.startswith(f"{VEHICLE} FAILSAFE cruise t=")]
    assert len(shown) == 1, lines
    assert (shown[0]["rate"], shown[0]["missed"]) == ("100.0/s", "0"), lines
    assert float(shown[0]["t"]) >= 5.99  # the current state, from the cache at once


def test_watch_says_how_many_samples_a_dropped_link_lost(tmp_path):
    # The service keeps 20 samples; watch's link is down while it publishes 100 (1 s of its
    # clock): back online, watch gets the last 20 from the cache and says the 80 are lost.
    endpoint = free_endpoint()
    tel = start_run(endpoint, PublisherHistory(sample_cache=20))
    link = CuttableLink(int(endpoint.rsplit(":", 1)[1]))
    zconf = consumer_config_file(tmp_path, link.endpoint)
    try:
        with Cli("watch", "--zenoh-config", zconf, "--prefix", PREFIX, "--interval", "0.2") as cli:
            cli.wait_line(lambda line: line == f"{VEHICLE} online", timeout=30)
            assert wait_for(lambda: tel.matched, timeout=10)
            drive(tel, 0, 50)
            cli.wait_line(lambda line: " t=0.490 " in line, timeout=10)
            link.cut()
            cli.wait_line(lambda line: line == f"{VEHICLE} offline", timeout=10)
            assert wait_for(lambda: not tel.matched, timeout=10)
            drive(tel, 50, 100)
            link.mend()
            cli.wait_line(lambda line: line == f"{VEHICLE} lost 80 samples in transit", timeout=15)
            drive(tel, 150, 10)
            line = cli.wait_line(lambda line: " t=1.590 " in line, timeout=10)
            cli.proc.send_signal(signal.SIGINT)
            status, lines, stderr = cli.finish(timeout=10)
    finally:
        link.close()
        tel.close()
    assert status == 0, stderr
    assert (values(line)["missed"], values(line)["lost"]) == ("80", "80"), line
    assert line.endswith(" online")
    assert sum(text.endswith("samples in transit") for text in lines) == 1, lines


def batch(at_s: float, samples: list[dict], alive: set[str], events: list[dict] = ()) -> Batch:
    return Batch(int(at_s * SECOND), samples, list(events), frozenset(alive))


def at_100_hz(steps: range, vehicle: str = "r1") -> list[dict]:
    """Samples of a vehicle publishing every 0.01 s of its own clock."""
    return [stamped(full_sample(i) | {"time": i * 0.01}, i, vehicle) for i in steps]


def test_dashboard_counts_gaps_and_rate_and_draws_the_screen():
    board = Dashboard("smlc/*/v1")
    assert board.update(batch(0.0, [], {"r1"})) == ["r1 online"]
    # A consumer joining: the service's cache (10 s at 100 Hz) arrives in a burst over two
    # batches 50 ms apart. The first spans too little of the vehicle's clock to tell a rate.
    board.update(batch(0.5, at_100_hz(range(10)), {"r1"}))
    assert values(board.plain_lines(int(0.5 * SECOND))[0])["rate"] == "-/s"
    assert not board.rates_known(int(0.5 * SECOND))
    board.update(batch(0.55, at_100_hz(range(10, 1000)), {"r1"}))
    # 990 samples in 50 ms of arrivals, but 100 per second of the vehicle's clock.
    assert board.rates_known(int(0.55 * SECOND))
    assert values(board.plain_lines(int(0.55 * SECOND))[0])["rate"] == "100.0/s"
    gap = at_100_hz(range(1002, 1100))  # 1000 and 1001 lost
    event = stamped(
        {"kind": "log", "level": "warning", "message": "lead lost", "time": 1.0, "wall_time": 0.0}, 0, "r1"
    )
    lost = batch(1.0, gap, {"r1"}, [event])
    lost = Batch(lost.received_ns, lost.samples, lost.events, lost.alive, (("r1", "telemetry", 2),))
    assert board.update(lost) == ["r1 lost 2 samples in transit", "r1 warning: lead lost"]
    (line,) = board.plain_lines(int(1.0 * SECOND))
    shown = values(line)
    # The last 2 s of vehicle time (8.99-10.99 s) hold 199 samples of 201 sent: 99/s received.
    assert (shown["missed"], shown["lost"], shown["rate"], shown["gap"]) == (
        "2",
        "2",
        "99.0/s",
        f"{full_sample(1099)['gap']:.3f}",
    )
    sample = full_sample(1099)
    assert shown["u_n_share"] == f"{abs(sample['u_n']) / (abs(sample['u_c']) + abs(sample['u_n'])):.0%}"
    screen = board.screen(int(1.0 * SECOND))
    assert "\x1b[1;31mFAILSAFE" in screen and "missed 2" in screen and "99.0 samples/s" in screen
    assert "last event: warning: lead lost" in screen and "m/s " in screen  # e in m/s in cruise
    gap_row = next(row for row in screen.splitlines() if row.startswith("  gap"))
    spark = gap_row[-40:]  # the gap grows sample by sample: the bars rise from lowest to highest
    assert spark == "".join(sorted(spark)) and (spark[0], spark[-1]) == (BARS[0], BARS[-1])
    assert board.update(batch(3.5, [], set())) == ["r1 offline"]  # and nothing for 2.5 s: 0/s
    assert board.plain_lines(int(3.5 * SECOND))[0].endswith(
        f"rate=0.0/s latency_us={sample['step_latency_us']:.0f} missed=2 lost=2 offline"
    )
    restart = at_100_hz(range(3))
    assert board.update(batch(4.0, restart, {"r1"})) == ["r1 online", "r1 new run (seq went back)"]
    # The new run is counted alone: 0.02 s of it tells no rate yet, 0.29 s does.
    assert values(board.plain_lines(int(4.5 * SECOND))[0])["rate"] == "-/s"
    board.update(batch(4.6, at_100_hz(range(3, 30)), {"r1"}))
    assert values(board.plain_lines(int(4.6 * SECOND))[0])["rate"] == "100.0/s"


def test_the_rate_is_the_vehicles_whatever_the_arrivals():
    board = Dashboard("smlc/*/v1")
    # Live at 100 Hz of vehicle time but delivered irregularly: a stall of 0.6 s, then the
    # 60 samples held up arrive in one batch.
    board.update(batch(0.0, at_100_hz(range(50)), {"r1"}))
    board.update(batch(0.7, at_100_hz(range(50, 110)), {"r1"}))
    assert values(board.plain_lines(int(0.7 * SECOND))[0])["rate"] == "100.0/s"
    # A vehicle at 20 Hz (a decimated stream) reads 20/s; the arrivals' pace does not matter.
    slow = [stamped(full_sample(i) | {"time": i * 0.05}, i, "r2") for i in range(40)]
    board.update(batch(0.8, slow[:5], {"r1", "r2"}))
    board.update(batch(0.85, slow[5:], {"r1", "r2"}))
    lines = {line.split()[0]: values(line) for line in board.plain_lines(int(0.85 * SECOND))}
    assert lines["r2"]["rate"] == "20.0/s" and lines["r1"]["rate"] == "100.0/s"


def test_watch_reports_refusals_and_redraws_on_a_terminal():
    err, out = io.StringIO(), io.StringIO()
    plain = Watch(
        Dashboard("x"), out, screen=False, interval=1.0, once=False, stop=threading.Event(), err=err
    )
    plain.refused("smlc/r1/v1/telemetry: unknown telemetry schema 'v9' (known: v1)")
    assert err.getvalue() == (
        "smlc-rover watch: refused smlc/r1/v1/telemetry: unknown telemetry schema 'v9' (known: v1)\n"
    )
    stop = threading.Event()
    with Watch(Dashboard("smlc/*/v1"), out, screen=True, interval=1.0, once=True, stop=stop) as tty:
        tty.refused("a reason")
        tty.consume(batch(0.0, [], set()))
        assert "waiting for telemetry" in out.getvalue() and not stop.is_set()
        tty.consume(batch(1.5, [stamped(full_sample(), 0, "r1")], {"r1"}))
        assert not stop.is_set()  # samples shown, but no rate yet from one batch
        tty.consume(batch(3.0, [stamped(full_sample(1), 1, "r1")], {"r1"}))
    text = out.getvalue()
    assert text.startswith("\x1b[?25l") and text.count("\x1b[H\x1b[J") == 3
    assert "refused a reason" in text and stop.is_set() and text.endswith("\x1b[?25h\n")
