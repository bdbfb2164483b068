"""The consumers' subcommands of `smlc-rover`: watch, record, plot and foxglove. Thin: parse, call."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from smlc_rover.consumers import foxglove_defaults as fox_defaults
from smlc_rover.outputs import require_writable
from smlc_rover.settings import ConfigError
from smlc_rover.telemetry.history import SubscriberHistory
from smlc_rover.telemetry.keys import DEFAULT_PREFIX, WILDCARD_VEHICLE

if TYPE_CHECKING:  # the feed imports zenoh: only the live commands load it, when they run
    from smlc_rover.consumers.feed import LiveFeed

Handler = Callable[[argparse.Namespace], int]


class CommandError(RuntimeError):
    """A consumer cannot start; the message says why (printed, exit status 2)."""


def _positive(text: str) -> float:
    """An argparse type: a number of seconds > 0."""
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def _non_negative(text: str) -> float:
    """An argparse type: a finite number of seconds >= 0."""
    value = float(text)
    if not 0 <= value < float("inf"):
        raise argparse.ArgumentTypeError(f"must be >= 0 and finite, got {text}")
    return value


def _count(text: str) -> int:
    """An argparse type: a whole number >= 0."""
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def _live_options(parser: argparse.ArgumentParser) -> None:
    """The options of every live consumer: which vehicle, which prefix, which Zenoh config, how long."""
    parser.add_argument(
        "--vehicle",
        default=WILDCARD_VEHICLE,
        metavar="ID",
        help="one vehicle id, or * for every vehicle (default)",
    )
    parser.add_argument(
        "--prefix", default=DEFAULT_PREFIX, help=f"telemetry key prefix (default {DEFAULT_PREFIX})"
    )
    parser.add_argument(
        "--zenoh-config",
        metavar="FILE",
        help="Zenoh JSON5 config (default: connect to tcp/127.0.0.1:7447, multicast scouting off)",
    )
    parser.add_argument("--duration", type=_positive, metavar="S", help="stop after S seconds")
    defaults = SubscriberHistory()
    parser.add_argument(
        "--history-samples",
        type=_count,
        default=defaults.samples,
        metavar="N",
        help="recent samples to ask each service's cache for on joining or on a "
        f"restart (default {defaults.samples}; 0: none)",
    )
    parser.add_argument(
        "--history-events",
        type=_count,
        default=defaults.events,
        metavar="N",
        help=f"events of the current run to ask for likewise (default {defaults.events}; 0: none)",
    )


def _say(command: str, text: str) -> None:
    """A message of `smlc-rover COMMAND` on stderr."""
    print(f"smlc-rover {command}: {text}", file=sys.stderr, flush=True)


def _open_feed(
    args: argparse.Namespace,
    command: str,
    on_refused: Callable[[str], None] | None = None,
    truth: bool = False,
) -> LiveFeed:
    """The live feed the options ask for (with `truth`, the simulator's truth records too), or
    CommandError saying why it cannot open."""
    import zenoh

    from smlc_rover.consumers.feed import LiveFeed
    from smlc_rover.telemetry.keys import KeyExprError
    from smlc_rover.telemetry.zconfig import ZenohConfigError

    refused = on_refused or (lambda reason: _say(command, f"refused {reason}"))
    try:
        history = SubscriberHistory(samples=args.history_samples, events=args.history_events)
        return LiveFeed(
            args.zenoh_config, args.vehicle, args.prefix, on_refused=refused, history=history, truth=truth
        )
    except (ZenohConfigError, KeyExprError, zenoh.ZError) as exc:
        raise CommandError(str(exc)) from exc


def cmd_watch(args: argparse.Namespace) -> int:
    """Live terminal dashboard."""
    from smlc_rover.consumers.dashboard import Dashboard
    from smlc_rover.consumers.feed import pump
    from smlc_rover.consumers.signals import stop_on_signals
    from smlc_rover.consumers.watch import Watch

    screen = sys.stdout.isatty()
    interval = args.interval if args.interval is not None else (0.25 if screen else 1.0)
    with stop_on_signals() as stop:
        dashboard = Dashboard(f"{args.prefix}/{args.vehicle}/v1")
        with Watch(
            dashboard, sys.stdout, screen=screen, interval=interval, once=args.once, stop=stop
        ) as watch:
            feed = _open_feed(args, "watch", on_refused=watch.refused)
            pump(feed, watch.consume, stop, args.duration)
    if not dashboard.samples:
        _say("watch", "no telemetry received")
        return 1
    return 0


def _spacing_policy(feed: LiveFeed) -> Callable[[str], tuple[float, float]]:
    """(h, d0) of a vehicle, from its service's status reply."""
    import zenoh

    from smlc_rover.consumers.truth_score import PolicyUnknown
    from smlc_rover.telemetry.subscriber import QueryFailed

    def policy_of(vehicle: str) -> tuple[float, float]:
        try:
            config = feed.subscriber.query_status(vehicle)["config"]
            return float(config["headway"]), float(config["standstill"])
        except (QueryFailed, zenoh.ZError) as exc:
            raise PolicyUnknown(f"its spacing policy is unknown: {exc}") from exc
        except (KeyError, TypeError, ValueError) as exc:
            raise PolicyUnknown(f"its status reply has no spacing policy ({exc!r})") from exc

    return policy_of


def cmd_record(args: argparse.Namespace) -> int:
    """MCAP recording of the telemetry (and of a simulator's truth, judged against it), closed
    properly on SIGINT and SIGTERM."""
    from smlc_rover.consumers.record import McapRecorder, record, summary_lines
    from smlc_rover.consumers.signals import stop_on_signals
    from smlc_rover.consumers.truth_score import TruthScore

    with stop_on_signals() as stop:
        feed = _open_feed(args, "record", truth=True)
        score = TruthScore(_spacing_policy(feed))
        try:
            recorder = McapRecorder(args.out, feed.keys.prefix)
        except OSError as exc:
            feed.close()
            raise CommandError(f"cannot write {args.out}: {exc}") from exc
        print(
            f"recording {feed.keys.telemetry} and {feed.keys.event} to {args.out} (Ctrl-C or SIGTERM stops)",
            flush=True,
        )
        try:
            record(feed, recorder, stop, args.duration, score)
        except OSError as exc:
            raise CommandError(f"writing {args.out} failed: {exc}") from exc
    print("\n".join(summary_lines(recorder, feed.refused, score)), flush=True)
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    """The paper's panels from a recording or a `simulate --csv` file."""
    from smlc_rover.consumers.plot_source import PlotSourceError, load_plot_data
    from smlc_rover.consumers.plots import NothingToPlot, plot_run

    try:
        require_writable(args.out, "--out")
        data = load_plot_data(args.input, args.vehicle)
    except (PlotSourceError, ConfigError) as exc:
        raise CommandError(str(exc)) from exc
    for note in data.notes:
        _say("plot", note)
    try:
        drawn = plot_run(data.columns, args.out, args.title or data.title)
    except NothingToPlot as exc:
        raise CommandError(str(exc)) from exc
    print(f"wrote {args.out} ({len(data.columns['t'])} steps)")
    print("\n".join(drawn_lines(drawn)))
    return 0


def drawn_lines(drawn: tuple[Any, ...]) -> list[str]:
    """What a figure shows, a line per panel (its lines and their finite points), then the
    panels left out for want of data and the regime spans shaded."""
    from smlc_rover.consumers.plots import PANELS

    lines = [f"  {d.title}: " + ", ".join(f"{label} {n}" for label, n in d.lines.items()) for d in drawn]
    titles = {d.title for d in drawn}
    missing = [p.title for p in PANELS if p.title not in titles]
    if missing:
        lines.append(f"  left out (no data): {', '.join(missing)}")
    spans = drawn[0].shaded if drawn else 0
    if spans:
        lines.append(f"  shaded: {spans} span(s) with the cruise regime in charge")
    return lines


def cmd_foxglove(args: argparse.Namespace) -> int:
    """Live bridge from Zenoh to a Foxglove WebSocket server."""
    from smlc_rover.consumers.feed import pump
    from smlc_rover.consumers.foxglove_bridge import FoxgloveBridge
    from smlc_rover.consumers.signals import stop_on_signals

    with stop_on_signals() as stop:
        feed = _open_feed(args, "foxglove")
        try:
            bridge = FoxgloveBridge(
                args.host,
                args.port,
                classic=not args.no_classic,
                replay_events=args.replay_events,
                backlog=args.backlog,
                grace_s=args.grace,
            )
        except Exception as exc:  # the SDK raises its own error types for bind failures
            feed.close()
            raise CommandError(f"cannot serve on {args.host}:{args.port}: {exc}") from exc
        print(
            f"Foxglove WebSocket on {bridge.url()}: in Foxglove, Open connection > "
            f"Foxglove WebSocket > {bridge.url()} (Ctrl-C stops)",
            flush=True,
        )
        try:
            pump(feed, bridge.forward, stop, args.duration)
        finally:
            bridge.close()
    print(f"forwarded {bridge.forwarded} samples; {feed.refused} payloads refused", flush=True)
    return 0


def _guarded(command: str, handler: Handler) -> Handler:
    """`handler` with CommandError turned into a message on stderr and exit status 2."""

    def run(args: argparse.Namespace) -> int:
        try:
            return handler(args)
        except CommandError as exc:
            _say(command, str(exc))
            return 2

    return run


def register_consumer_commands(sub: Any) -> None:
    """Add watch, record, plot and foxglove to the `smlc-rover` subparsers `sub`."""
    watch = sub.add_parser("watch", help="live terminal dashboard of the Zenoh telemetry")
    _live_options(watch)
    watch.add_argument(
        "--interval",
        type=_positive,
        metavar="S",
        help="refresh period (default 0.25 s on a terminal, 1 s otherwise)",
    )
    watch.add_argument(
        "--once",
        action="store_true",
        help="print once samples and their rate are known, then exit (status 1 if none by --duration)",
    )
    watch.set_defaults(func=_guarded("watch", cmd_watch))

    rec = sub.add_parser("record", help="record the Zenoh telemetry to an MCAP file")
    rec.add_argument("--out", required=True, metavar="FILE.mcap", help="the MCAP file to write")
    _live_options(rec)
    rec.set_defaults(func=_guarded("record", cmd_record))

    plot = sub.add_parser("plot", help="the paper's figure panels from a recording or a CSV")
    plot.add_argument(
        "input", metavar="FILE.mcap|FILE.csv", help="an MCAP recording or a `simulate --csv` file"
    )
    plot.add_argument("--out", required=True, metavar="FILE.png", help="the PNG to write")
    plot.add_argument("--vehicle", metavar="ID", help="the vehicle to plot (MCAP with several)")
    plot.add_argument("--title", help="figure title (default: file and vehicle)")
    plot.set_defaults(func=_guarded("plot", cmd_plot))

    fox = sub.add_parser("foxglove", help="serve the Zenoh telemetry live to Foxglove (WebSocket)")
    _live_options(fox)
    fox.add_argument(
        "--host",
        default=fox_defaults.HOST,
        help=f"address to bind (default {fox_defaults.HOST}: this machine only)",
    )
    fox.add_argument(
        "--port",
        type=int,
        default=fox_defaults.PORT,
        help=f"TCP port (default {fox_defaults.PORT}; 0 picks a free one)",
    )
    fox.add_argument(
        "--no-classic",
        action="store_true",
        help="serve foxglove-sdk's subprotocol only, without the front that also "
        "admits foxglove.websocket.v1 clients",
    )
    fox.add_argument(
        "--replay-events",
        type=_count,
        default=fox_defaults.REPLAY_EVENTS,
        metavar="N",
        help="events of a vehicle's current run sent to each new subscriber "
        f"(default {fox_defaults.REPLAY_EVENTS})",
    )
    fox.add_argument(
        "--backlog",
        type=_count,
        default=fox_defaults.BACKLOG,
        metavar="N",
        help=f"messages buffered per client before the oldest is dropped (default {fox_defaults.BACKLOG})",
    )
    fox.add_argument(
        "--grace",
        type=_non_negative,
        default=fox_defaults.GRACE_S,
        metavar="S",
        help="hold a newly seen vehicle's payloads S seconds, so connected clients "
        f"subscribe before they flow (default {fox_defaults.GRACE_S})",
    )
    fox.set_defaults(func=_guarded("foxglove", cmd_foxglove))
