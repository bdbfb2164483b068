"""One ArduPilot SITL session of the JSON backend: frames sequenced, the world stepped, states out.

Pure: datagrams and the sender's address in, reply lines out; the caller owns the socket.
Sequencing, as SIM_JSON.cpp counts frames (see sitl.ardupilot_json):

- the first frame, a frame_count lower than the last, a jump of more than MAX_GAP_S of
  frames, or a frame from another address is a (re)start: a new world, stepped once;
- every frame is stepped by dt = 1 / (its own frame_rate): ArduPilot starts at 1200 Hz and
  moves toward SIM_RATE_HZ by at most 1 Hz per frame, judging the rate from the physics'
  time steps (SIM_JSON.cpp), so a backend that kept the first rate would keep it at 1200;
- the same frame_count again (ArduPilot resending while it waits) is answered with the
  same reply, without stepping;
- a frame_count ahead by n steps n frames under its throttle (n - 1 are counted lost).

Until the scenario starts (`ardupilot.start`), the ego is parked at its start position and
the lead waits at its t = 0 position, standing still (a held lead that reported its start
speed would be extrapolated ahead by any estimator); the scenario then begins at t = 0 in a fresh world, so a
run does not depend on how long ArduPilot took to boot. Physics time (the timestamp
ArduPilot runs on) adds up every frame's dt since the restart. After every frame of a started
scenario `on_truth` hears the true state (sitl.truth publishes it).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

from sitl.ardupilot_json import PacketError, ServoFrame, decode_servo, state_line
from sitl.config import SitlConfig
from sitl.counters import nonzero_summary
from sitl.endpoint import make_lead, make_world
from sitl.world import Sample, World
from smlc_rover.world.scenarios import LeadState, LeadTrajectory

log = logging.getLogger("sitl")

MAX_GAP_S = 1.0
"""A frame_count jump of more frames than this many seconds' worth is a restart, not a loss."""


@dataclass
class JsonCounters:
    """Frames answered, and the frames and datagrams handled otherwise, by cause."""

    frames: int = 0
    duplicates: int = 0
    lost: int = 0
    restarts: int = 0
    rate_changes: int = 0
    no_throttle_channel: int = 0
    foreign: int = 0
    malformed: int = 0

    def summary(self) -> str:
        """The non-zero counters as `name=count` words."""
        return nonzero_summary(self)


class HeldLead:
    """A lead standing still at its t = 0 position until the scenario starts."""

    def __init__(self, lead: LeadTrajectory) -> None:
        self._state = (lead.state(0.0)[0], 0.0, 0.0)

    def state(self, t: float) -> LeadState:
        return self._state


class JsonSession:
    """The world as ArduPilot's frames drive it; `on_world` hears of every new world."""

    def __init__(
        self,
        config: SitlConfig,
        on_world: Callable[[World], None],
        on_truth: Callable[[float, Sample], None] | None = None,
    ) -> None:
        """on_truth(physics time, sample) after every frame of a started scenario."""
        self.config = config
        self.on_world = on_world
        self.on_truth = on_truth
        self.counters = JsonCounters()
        self.lead, self.ego_initial = make_lead(config)
        self.world: World | None = None
        self.started = False
        self.peer: object = None
        self.frame_rate = 0
        self.frames = 0
        self.timestamp = 0.0
        """Physics time [s] since ArduPilot (re)started: what ArduPilot's clock follows."""
        self._last_count = -1
        self._reply = b""

    @property
    def finished(self) -> bool:
        """Whether the scenario has run the configured duration (0: never)."""
        duration = self.config.clock.duration
        world = self.world
        return self.started and duration > 0 and world is not None and world.t >= duration - 1e-9

    def handle(self, data: bytes, peer: object) -> bytes | None:
        """The reply to one datagram from `peer`, or None (counted) if it is not a servo frame."""
        try:
            frame = decode_servo(data)
        except PacketError as exc:
            setattr(self.counters, exc.kind, getattr(self.counters, exc.kind) + 1)
            log.debug("ignored datagram from %s: %s", peer, exc)
            return None
        steps = self._sequence(frame, peer)
        if steps:
            throttle = frame.throttle(self.config.ardupilot.throttle_channel)
            if throttle is None:
                self.counters.no_throttle_channel += 1
            for _ in range(steps):
                self._advance(0.0 if throttle is None else throttle)
            self._reply = self._state()
        self.counters.frames += 1
        return self._reply

    def _sequence(self, frame: ServoFrame, peer: object) -> int:
        """How many frames to step for this one (0: a duplicate), restarting when it is due."""
        gap = frame.frame_count - self._last_count
        if self.world is None or peer != self.peer or gap < 0 or gap > MAX_GAP_S * self.frame_rate:
            if self.world is not None:
                self.counters.restarts += 1
                log.info(
                    "ArduPilot restarted (frame %d from %s): the world restarts", frame.frame_count, peer
                )
            self._restart(frame, peer)
            return 1
        if gap == 0:
            self.counters.duplicates += 1
            return 0
        if frame.frame_rate != self.frame_rate:
            self._follow_rate(frame.frame_rate)
        self.counters.lost += gap - 1
        self._last_count = frame.frame_count
        return gap

    def _follow_rate(self, rate: int) -> None:
        """Step at ArduPilot's new frame rate from this frame on (the first change is logged)."""
        if not self.counters.rate_changes:
            log.info("ArduPilot moves its frame rate from %d Hz: following it", self.frame_rate)
        self.counters.rate_changes += 1
        self.frame_rate = rate
        assert self.world is not None
        self.world.retime(1.0 / rate)

    def _restart(self, frame: ServoFrame, peer: object) -> None:
        """A new session: ArduPilot's rate, physics time 0, the scenario held unless immediate."""
        self.peer, self.frame_rate = peer, frame.frame_rate
        self._last_count = frame.frame_count
        self.frames = 0
        self.timestamp = 0.0
        self.started = self.config.ardupilot.start == "immediately"
        if self.started:
            self._new_world(self.lead, self.ego_initial)
        else:
            parked = (self.ego_initial[0],) + (0.0,) * (len(self.ego_initial) - 1)
            self._new_world(HeldLead(self.lead), parked)

    def _new_world(self, lead: LeadTrajectory, ego_initial: tuple[float, ...]) -> None:
        self.world = make_world(self.config, 1.0 / self.frame_rate, lead, ego_initial)
        self.on_world(self.world)

    def _advance(self, throttle: float) -> None:
        """One physics frame: start the scenario when it is due, then step (or stay parked)."""
        assert self.world is not None
        self.frames += 1
        self.timestamp += self.world.dt
        timeout = self.config.ardupilot.start_timeout
        if not self.started and (throttle != 0.0 or 0 < timeout <= self.timestamp + 1e-9):
            self.started = True
            log.info("scenario %s starts at physics time %.3f s", self.config.scenario, self.timestamp)
            self._new_world(self.lead, self.ego_initial)
        if self.started:
            sample = self.world.step(throttle)
            if self.on_truth is not None:
                self.on_truth(self.timestamp, sample)
        else:
            self.world.step(0.0, braking=True)

    def _state(self) -> bytes:
        assert self.world is not None
        cfg = self.config
        return state_line(self.timestamp, self.world.sample, cfg.home, cfg.sensor, cfg.ardupilot.rc_neutral)
