"""`smlc-sitl --ardupilot-json`: the plant as ArduPilot SITL's JSON physics backend, on UDP.

ArduPilot (`ardurover --model JSON:ADDRESS`) sends a servo frame per physics step to
ardupilot.address:port and waits for the answer; each datagram is answered to its sender
(SIM_JSON.cpp replies nowhere else). After every frame the lead's own MAVLink system
(sitl.endpoint in lead-only mode) emits what is due on ardupilot.lead_links, so ArduPilot,
connected there by a serial port, routes the lead to the service and ground stations.
With `truth.enabled` the true state goes out on Zenoh after every frame (sitl.truth).
Single-threaded: `run` owns everything but `stop`.
"""

from __future__ import annotations

import errno
import logging
import select
import socket
import threading

from sitl.config import HomeConfig, SitlConfig
from sitl.endpoint import POLL_MAX, Endpoint
from sitl.json_session import JsonSession
from sitl.truth import TruthPublisher
from smlc_rover.settings import ConfigError

log = logging.getLogger("sitl")

MAX_DATAGRAM = 65536
READS_PER_WAKE = 64
"""Datagrams read per wake-up before the lead link gets its turn (a flood cannot starve it)."""


def home_argument(home: HomeConfig) -> str:
    """ardurover's --home LAT,LON,ALT,YAW for this home: its origin is then ours."""
    return f"{home.lat},{home.lon},{home.alt:g},{home.heading:g}"


class JsonBackend:
    """ArduPilot's physics on a UDP socket and the lead on its MAVLink links."""

    def __init__(self, config: SitlConfig) -> None:
        self.config = config
        self.endpoint = Endpoint(config, lead_only=True)
        self.truth: TruthPublisher | None = None
        cfg = config.ardupilot
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((cfg.address, cfg.port))
        except OSError as exc:
            self.close()
            key = "ardupilot.port" if exc.errno in (errno.EADDRINUSE, errno.EACCES) else ("ardupilot.address")
            raise ConfigError(f"{key}: cannot listen on udp {cfg.address}:{cfg.port}: {exc}") from exc
        self.sock.setblocking(False)
        self.truth = TruthPublisher(config.truth) if config.truth.enabled else None
        self.session = JsonSession(
            config, on_world=self.endpoint.restart, on_truth=self.truth.publish if self.truth else None
        )
        self._stop = threading.Event()

    @property
    def local_port(self) -> int:
        """The UDP port ArduPilot's frames come to (the one the OS chose for port 0)."""
        return self.sock.getsockname()[1]

    def run(self) -> None:
        """Answer frames and serve the lead until `stop` or the scenario's duration."""
        while not self._stop.is_set() and not self.session.finished:
            links = [fd for fd in (link.fileno() for link in self.endpoint.links) if fd is not None]
            watched: list[socket.socket | int] = [self.sock, *links]
            ready, _, _ = select.select(watched, [], [], POLL_MAX)
            if self.sock in ready:
                self._serve()
            if any(fd in links for fd in ready):
                self.endpoint.poll(0.0)
        log.info(
            "ArduPilot frames: %s; lead link ignored: %s",
            self.session.counters.summary() or "none",
            self.endpoint.counters.summary() or "nothing",
        )

    def _serve(self) -> None:
        """Answer the frames that have arrived, then emit the lead's messages now due."""
        for _ in range(READS_PER_WAKE):
            try:
                data, peer = self.sock.recvfrom(MAX_DATAGRAM)
            except BlockingIOError:
                break
            except OSError as exc:  # e.g. ICMP port unreachable from a vanished peer
                log.debug("JSON socket: %s", exc)
                continue
            reply = self.session.handle(data, peer)
            if reply is None:
                continue
            try:
                self.sock.sendto(reply, peer)
            except OSError as exc:
                log.debug("JSON reply to %s failed: %s", peer, exc)
            self._emit_lead()
            if self.session.finished:
                break

    def bound_urls(self) -> list[str]:
        """The JSON socket (udpin:HOST:PORT) and the lead's links, with the ports bound."""
        host, port = self.sock.getsockname()[:2]
        return [f"udpin:{host}:{port}", *self.endpoint.bound_urls()]

    def _emit_lead(self) -> None:
        """The lead's messages now due, stamped with physics time (ArduPilot's clock).

        A held scenario starts in a fresh world at t = 0; stamped with the world's time the
        lead would go back in time there, and a service would take it for a new lead.
        """
        world = self.session.world
        assert world is not None
        self.endpoint.clock_offset = self.session.timestamp - world.t
        self.endpoint.emit_period()

    def stop(self) -> None:
        """Ask `run` to return (safe from another thread)."""
        self._stop.set()

    def close(self) -> None:
        """Close the socket, the lead's links and the truth publisher."""
        self.sock.close()
        self.endpoint.close()
        if self.truth is not None:
            self.truth.close()

    def __enter__(self) -> JsonBackend:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
