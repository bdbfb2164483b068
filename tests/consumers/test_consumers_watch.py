"""`smlc-rover watch`: plain lines when stdout is not a terminal (real Zenoh on loopback), the screen."""

from __future__ import annotations

import io
import signal
import threading

from consumer_helpers import PREFIX, VEHICLE, Cli, Publisher, full_sample, stamped, wait_for

from smlc_rover.consumers.dashboard import Dashboard
from smlc_rover.consumers.feed import Batch
from smlc_rover.consumers.sparkline import BARS
from smlc_rover.consumers.watch import Watch

SECOND = 1_000_000_000


def values(line: str) -> dict[str, str]:
    """The key=value pairs of a plain dashboard line."""
    return dict(token.split("=", 1) for token in line.split() if "=" in token)


def test_plain_lines_follow_a_vehicle_coming_and_going(telemetry, zconf):
    with Cli("watch", "--zenoh-config", zconf, "--prefix", PREFIX, "--interval", "0.2") as cli, \
            Publisher(telemetry) as publisher:
        cli.wait_line(lambda line: line == f"{VEHICLE} online", timeout=30)
        assert wait_for(lambda: telemetry.matched, timeout=10)
        telemetry.publish_event({"kind": "transition", "time": 0.0, "from_state": "STANDBY",
                                 "to_state": "ACTIVE", "reason": "armed in MANUAL"})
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
    step = round(float(shown["t"]) - full_sample(0)["time"])  # full_sample(i)["time"] = i + const
    sent = full_sample(step)
    assert shown["gap"] == f"{sent['gap']:.3f}" and shown["speed"] == f"{sent['ego_speed']:.3f}"
    assert shown["e"] == f"{sent['e']:+.4f}" and shown["throttle"] == f"{sent['throttle']:+.3f}"
    assert (shown["u_c"], shown["u_n"]) == (f"{sent['u_c']:+.3f}", f"{sent['u_n']:+.3f}")
    assert (shown["k"], shown["alpha"], shown["q"]) == (
        f"{sent['k']:.3f}", f"{sent['alpha']:.3f}", f"{sent['q']:.3f}")
    assert shown["latency_us"] == f"{sent['step_latency_us']:.0f}" and shown["missed"] == "0"
    assert 100 < float(shown["rate"].removesuffix("/s")) < 1000  # published at about 500 Hz
    assert line.endswith(" online") and float(values(first)["t"]) < float(shown["t"])


def test_once_exits_after_the_first_values_or_fails_without_any(telemetry, zconf):
    with Cli("watch", "--zenoh-config", zconf, "--prefix", PREFIX, "--once", "--interval",
             "0.1") as cli, Publisher(telemetry) as publisher:
        assert wait_for(lambda: telemetry.matched, timeout=30)
        publisher.start()
        status, lines, stderr = cli.finish(timeout=10)
    assert status == 0, stderr
    shown = [values(line) for line in lines if line.startswith(f"{VEHICLE} FAILSAFE cruise t=")]
    assert len(shown) == 1, lines
    assert 100 < float(shown[0]["rate"].removesuffix("/s")) < 1000  # published at about 500 Hz

    with Cli("watch", "--zenoh-config", zconf, "--prefix", "nobody", "--once", "--duration",
             "0.5") as cli:
        status, lines, stderr = cli.finish(timeout=30)
    assert status == 1 and lines == [] and "no telemetry received" in stderr


def batch(at_s: float, samples: list[dict], alive: set[str], events: list[dict] = ()) -> Batch:
    return Batch(int(at_s * SECOND), samples, list(events), frozenset(alive))


def test_dashboard_counts_gaps_and_rate_and_draws_the_screen():
    board = Dashboard("smlc/*/v1")
    assert board.update(batch(0.0, [], {"r1"})) == ["r1 online"]
    board.update(batch(0.5, [stamped(full_sample(i), i, "r1") for i in range(50)], {"r1"}))
    # One batch (a consumer joining: history included) tells nothing of the rate.
    assert values(board.plain_lines(int(0.5 * SECOND))[0])["rate"] == "-/s"
    assert not board.rates_known(int(0.5 * SECOND))
    gap = [stamped(full_sample(i), i, "r1") for i in range(52, 78)]  # 50 and 51 lost
    event = stamped({"kind": "log", "level": "warning", "message": "lead lost", "time": 1.0,
                     "wall_time": 0.0}, 0, "r1")
    lost = batch(1.0, gap, {"r1"}, [event])
    lost = Batch(lost.received_ns, lost.samples, lost.events, lost.alive, (("r1", "telemetry", 2),))
    assert board.update(lost) == ["r1 lost 2 samples in transit", "r1 warning: lead lost"]
    assert board.rates_known(int(1.0 * SECOND))
    (line,) = board.plain_lines(int(1.0 * SECOND))
    shown = values(line)
    assert (shown["missed"], shown["lost"], shown["rate"], shown["gap"]) == (
        "2", "2", "52.0/s", f"{full_sample(77)['gap']:.3f}")  # 26 samples in the 0.5 s since the first
    sample = full_sample(77)
    assert shown["u_n_share"] == f"{abs(sample['u_n']) / (abs(sample['u_c']) + abs(sample['u_n'])):.0%}"
    screen = board.screen(int(1.0 * SECOND))
    assert "\x1b[1;31mFAILSAFE" in screen and "missed 2" in screen and "52.0 samples/s" in screen
    assert "last event: warning: lead lost" in screen and "m/s " in screen  # e in m/s in cruise
    gap_row = next(row for row in screen.splitlines() if row.startswith("  gap"))
    spark = gap_row[-40:]  # the gap grows sample by sample: the bars rise from lowest to highest
    assert spark == "".join(sorted(spark)) and (spark[0], spark[-1]) == (BARS[0], BARS[-1])
    assert board.update(batch(3.5, [], set())) == ["r1 offline"]
    assert board.plain_lines(int(3.5 * SECOND))[0].endswith(
        "rate=0.0/s latency_us=77 missed=2 lost=2 offline")
    restart = [stamped(full_sample(i), i, "r1") for i in range(3)]
    assert board.update(batch(4.0, restart, {"r1"})) == ["r1 online", "r1 new run (seq went back)"]
    assert values(board.plain_lines(int(4.5 * SECOND))[0])["rate"] == "0.9/s"  # 3 in 3.5 s since 1.0 s


def test_watch_reports_refusals_and_redraws_on_a_terminal():
    err, out = io.StringIO(), io.StringIO()
    plain = Watch(Dashboard("x"), out, screen=False, interval=1.0, once=False,
                  stop=threading.Event(), err=err)
    plain.refused("smlc/r1/v1/telemetry: unknown telemetry schema 'v9' (known: v1)")
    assert err.getvalue() == ("smlc-rover watch: refused smlc/r1/v1/telemetry: unknown telemetry "
                              "schema 'v9' (known: v1)\n")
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
