"""Whether the autopilot's own estimate may be driven on, and whether it still streams as asked.

Pure (times are passed in). Two things a companion cannot take for granted, seen under
ArduPilot Rover SITL (docs/ardupilot.md):

- Until EKF3 uses GPS (about 20 s after boot) ArduPilot's LOCAL_POSITION_NED comes from its
  fallback (DCM) estimate and its HEARTBEAT says MAV_STATE_CRITICAL; in MANUAL it takes no
  EKF failsafe action itself. The service therefore drives only while the heartbeat's
  system_status is one of `healthy_states` and, when `ekf_flags` is not 0, the latest
  EKF_STATUS_REPORT (at most `ekf_timeout` s old) has every one of those flags set;
  otherwise it fails safe (throttle 0), on the way in and whenever the estimate degrades.
- Another ground station (MAVProxy re-sends REQUEST_DATA_STREAM every 15 s) can overwrite
  the intervals the service set with SET_MESSAGE_INTERVAL. The service watches the
  position stream that paces it: once it has streamed, a gap of more than
  `rate_watch_periods` control periods (default 10: within failsafe.state_timeout, above
  a loaded companion's jitter) re-requests every rate, at most once per `rerequest_hold` s.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

from smlc_rover.mavlink import VehicleStatus
from smlc_rover.settings import require, require_in

MAV_STATE_STANDBY, MAV_STATE_ACTIVE = 3, 4
EKF_ATTITUDE, EKF_VELOCITY_HORIZ, EKF_POS_HORIZ_REL, EKF_POS_HORIZ_ABS = 0x1, 0x2, 0x8, 0x10


@dataclass(frozen=True)
class AutopilotConfig:
    """The autopilot-health gate and the rate watch (see the module docstring)."""

    healthy_states: tuple[int, ...] = (MAV_STATE_STANDBY, MAV_STATE_ACTIVE)
    ekf_flags: int = 0
    ekf_timeout: float = 1.0
    ekf_rate_hz: float = 10.0
    rate_watch_periods: float = 10.0
    rerequest_hold: float = 1.0

    def __post_init__(self) -> None:
        require(
            all(0 <= s <= 8 for s in self.healthy_states) and bool(self.healthy_states),
            "healthy_states",
            "must list MAV_STATE values in 0..8",
        )
        require(0 <= self.ekf_flags < 2**16, "ekf_flags", "must be an EKF_STATUS_FLAGS mask")
        require_in(self.ekf_timeout, "ekf_timeout", 0.05, 60.0, "s")
        require_in(self.ekf_rate_hz, "ekf_rate_hz", 0.1, 100.0, "Hz")
        require_in(self.rate_watch_periods, "rate_watch_periods", 1.5, 1000.0, "periods")
        require_in(self.rerequest_hold, "rerequest_hold", 0.05, 60.0, "s")


class EkfReport(NamedTuple):
    """The latest EKF_STATUS_REPORT: its flags, and when it arrived (service clock, s)."""

    flags: int
    arrived: float


def estimate_problem(
    config: AutopilotConfig, status: VehicleStatus | None, ekf: EkfReport | None, now: float
) -> str | None:
    """Why the autopilot's estimate must not be driven on now (None: it may)."""
    if status is not None and status.system_status not in config.healthy_states:
        return f"autopilot system status {status.system_status} (MAV_STATE)"
    if not config.ekf_flags:
        return None
    if ekf is None or now - ekf.arrived > config.ekf_timeout:
        return "no recent EKF_STATUS_REPORT"
    missing = config.ekf_flags & ~ekf.flags
    return f"EKF flags 0x{ekf.flags:x} lack 0x{missing:x}" if missing else None


class RateWatch:
    """Says when the pacing position stream has gone quiet enough to re-request the rates."""

    def __init__(self, config: AutopilotConfig, period: float) -> None:
        self.gap = config.rate_watch_periods * period
        self.hold = config.rerequest_hold
        self.last_position: float | None = None
        self.last_request = -float("inf")

    def position(self, now: float) -> None:
        """A new vehicle position arrived at `now`."""
        self.last_position = now

    def requested(self, now: float) -> None:
        """The rates were (re)requested at `now`."""
        self.last_request = now

    def due(self, now: float) -> bool:
        """True if the stream streamed once, is now quiet for the gap, and no request is recent."""
        return (
            self.last_position is not None
            and now - self.last_position > self.gap
            and now - self.last_request > self.hold
        )
