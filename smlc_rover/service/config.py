"""The service's configuration: TOML file + `key=value` overrides, validated, errors naming the key."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, NamedTuple

from smlc_rover.core.acc import CruiseConfig
from smlc_rover.core.controller import ControllerConfig
from smlc_rover.core.estimator import EstimatorConfig
from smlc_rover.core.presets import noisy_sensors_controller, noisy_sensors_estimator
from smlc_rover.core.spacing import SpacingPolicy
from smlc_rover.core.types import ActuatorConfig, StateLimits
from smlc_rover.mavlink import MavlinkSettings
from smlc_rover.service.accel_check import AccelCheckConfig
from smlc_rover.service.alignment import AlignmentConfig
from smlc_rover.service.autopilot_health import AutopilotConfig
from smlc_rover.settings import (
    ConfigError,
    from_mapping,
    load_toml_text,
    merge_overrides,
    read_config_text,
    require,
    require_in,
    to_mapping,
)
from smlc_rover.telemetry.keys import KeyExprError, validate_prefix, validate_vehicle_id


@dataclass(frozen=True)
class ControlConfig:
    """The loop: rate, what paces it, the throttle slew limit, and an off switch.

    trigger "timer" steps every 1/rate_hz s of the companion's clock (a real rover);
    "ego_position" steps when the vehicle's LOCAL_POSITION_NED brings a newer time, with
    dt from its timestamps; "lockstep" does the same on the vehicle's own clock (every
    timeout counts vehicle seconds) and acknowledges each position with SYSTEM_TIME, which
    is what steps a lockstep SITL (`smlc-sitl --lockstep`; never on a real vehicle).
    lockstep_spin_us: in lockstep only, how long the loop polls for the SITL's next period
    before it sleeps in select() (spin_wait: both sides skip a wake-up; off on one CPU).
    """

    rate_hz: float = 100.0
    trigger: Literal["timer", "ego_position", "lockstep"] = "timer"
    slew_rate: float = 4.0
    enabled: bool = True
    lockstep_spin_us: float = 500.0

    def __post_init__(self) -> None:
        require_in(self.rate_hz, "rate_hz", 1.0, 1000.0, "Hz")
        require_in(self.slew_rate, "slew_rate", 0.0, 1000.0, "throttle/s (0: no limit)")
        require_in(self.lockstep_spin_us, "lockstep_spin_us", 0.0, 10000.0, "us (0: never spin)")

    @property
    def period(self) -> float:
        """The control period [s]."""
        return 1.0 / self.rate_hz


@dataclass(frozen=True)
class LeadConfig:
    """Where the lead comes from: its own MAVLink messages (mavlink.lead_system) or the
    forward rangefinder's DISTANCE_SENSOR (the gap itself)."""

    source: Literal["mavlink", "range"] = "mavlink"


class JumpGate(NamedTuple):
    """How far a sample may lie from the estimate's prediction before it is rejected."""

    position: float  # [m]
    speed: float  # [m/s]


@dataclass(frozen=True)
class FailsafeConfig:
    """Timeouts [s]: ego state older than state_timeout -> FAILSAFE (throttle 0); a lead older
    than lead_timeout -> cruise; no vehicle heartbeat for heartbeat_timeout -> WAITING.
    FAILSAFE ends after recovery_steps good control steps in a row (no flapping).
    An ego sample whose position (speed) is more than position_jump m (speed_jump m/s)
    from the estimate's prediction is rejected, a lead sample likewise with lead_jump m
    (lead_speed_jump m/s); a stream of them fails the state and restarts the estimates.
    A throttle that has not gone out for delivery_timeout s while driving fails the state
    and stops the systemd watchdog. A lead estimate nearer than min_gap m (0: behind the
    ego; negative for a virtual reference the rover may pass, as paper-acc's) fails safe.
    A lead lost for blind_cruise s brings the rover to a stop (cruise limit 0) until a lead
    is seen again (0: cruise on at the speed it had, without a time limit).
    action: what FAILSAFE does beyond throttle 0, which coasts: "hold" also asks the
    autopilot for HOLD, which brakes to a stop (the pilot re-engages by selecting MANUAL).
    Ranges: docs/hardening.md.
    """

    state_timeout: float = 0.2
    lead_timeout: float = 0.5
    heartbeat_timeout: float = 3.0
    recovery_steps: int = 10
    position_jump: float = 2.0
    speed_jump: float = 5.0
    lead_jump: float = 2.0
    lead_speed_jump: float = 5.0
    delivery_timeout: float = 0.5
    min_gap: float = 0.0
    blind_cruise: float = 5.0
    action: Literal["coast", "hold"] = "coast"

    def __post_init__(self) -> None:
        require_in(self.state_timeout, "state_timeout", 0.001, 10.0, "s")
        require_in(self.blind_cruise, "blind_cruise", 0.0, 3600.0, "s (0: no limit)")
        require_in(self.lead_timeout, "lead_timeout", 0.001, 60.0, "s")
        # MAVLink heartbeats come at 1 Hz: under two of them WAITING and ACTIVE flap.
        require_in(self.heartbeat_timeout, "heartbeat_timeout", 2.0, 60.0, "s (two 1 Hz heartbeats at least)")
        require_in(self.recovery_steps, "recovery_steps", 1, 100_000, "steps")
        for key in ("position_jump", "lead_jump"):
            require_in(getattr(self, key), key, 0.01, 1000.0, "m")
        for key in ("speed_jump", "lead_speed_jump"):
            require_in(getattr(self, key), key, 0.01, 100.0, "m/s")
        require_in(self.delivery_timeout, "delivery_timeout", 0.002, 10.0, "s")
        require_in(self.min_gap, "min_gap", -10.0, 100.0, "m")

    @property
    def ego_gate(self) -> JumpGate:
        """The ego's gate: position_jump, speed_jump."""
        return JumpGate(self.position_jump, self.speed_jump)

    @property
    def lead_gate(self) -> JumpGate:
        """The lead's gate: lead_jump, lead_speed_jump."""
        return JumpGate(self.lead_jump, self.lead_speed_jump)


@dataclass(frozen=True)
class TelemetryConfig:
    """Zenoh telemetry: key prefix and vehicle id (keys `{prefix}/{vehicle_id}/v1/...`),
    one sample every `decimation` steps, and an optional Zenoh JSON5 config file. For late
    and lossy subscribers the publisher caches the last `sample_cache` samples and
    `event_cache` events of the run, and sends a miss-detection heartbeat every
    `heartbeat_s` (docs/telemetry.md). It answers at most `max_queries_per_s` status and
    params queries per second over all peers, so a query flood cannot starve the loop. Its
    worker puts what the loop queued every `publish_interval_s`: a sample waits that long
    at most, and each wake-up of the worker costs more CPU than the puts it makes."""

    enabled: bool = True
    prefix: str = "smlc"
    vehicle_id: str = "rover1"
    decimation: int = 1
    zenoh_config: str | None = None
    sample_cache: int = 500
    event_cache: int = 1000
    heartbeat_s: float = 0.5
    max_queries_per_s: float = 50.0
    publish_interval_s: float = 0.02

    def __post_init__(self) -> None:
        require_in(self.decimation, "decimation", 1, 100_000, "steps")
        require_in(self.publish_interval_s, "publish_interval_s", 0.001, 0.1, "s")
        require_in(self.sample_cache, "sample_cache", 1, 1_000_000, "samples")
        require_in(self.event_cache, "event_cache", 1, 1_000_000, "events")
        require_in(self.heartbeat_s, "heartbeat_s", 0.01, 60.0, "s")
        require_in(self.max_queries_per_s, "max_queries_per_s", 0.1, 10_000.0, "queries/s")
        for key, check in (("prefix", validate_prefix), ("vehicle_id", validate_vehicle_id)):
            try:
                check(getattr(self, key))
            except KeyExprError as exc:
                raise ConfigError(f"{key}: {exc}") from None


@dataclass(frozen=True)
class CheckpointConfig:
    """Learned state saved atomically every period_s and at stop; warm_start resumes from it."""

    path: str | None = None
    period_s: float = 30.0
    warm_start: bool = True

    def __post_init__(self) -> None:
        require_in(self.period_s, "period_s", 1.0, 86_400.0, "s")
        require(self.path is None or self.path != "", "path", "must be a file path (omit to disable)")


@dataclass(frozen=True)
class InstanceConfig:
    """One service per vehicle: the directory of its lock file (smlc_rover.service.instance);
    unset, the checkpoint's directory (the unit's StateDirectory); with neither, no lock
    file (the exclusive bind of the link still refuses a second service on the port)."""

    lock_dir: str | None = None

    def __post_init__(self) -> None:
        require(
            self.lock_dir is None or self.lock_dir != "",
            "lock_dir",
            "must be a directory (omit for the default)",
        )


def _mavlink_with_lead() -> MavlinkSettings:
    return MavlinkSettings(lead_system=2)


@dataclass(frozen=True)
class ServiceConfig:
    """Everything `smlc-rover run` needs; `config/rover.toml` ships these defaults."""

    mavlink: MavlinkSettings = field(default_factory=_mavlink_with_lead)
    control: ControlConfig = field(default_factory=ControlConfig)
    actuator: ActuatorConfig = field(default_factory=ActuatorConfig)
    lead: LeadConfig = field(default_factory=LeadConfig)
    spacing: SpacingPolicy = field(default_factory=SpacingPolicy)
    controller: ControllerConfig = field(default_factory=noisy_sensors_controller)
    cruise: CruiseConfig = field(
        default_factory=lambda: CruiseConfig(controller=noisy_sensors_controller(follow=False))
    )
    estimator: EstimatorConfig = field(default_factory=noisy_sensors_estimator)
    failsafe: FailsafeConfig = field(default_factory=FailsafeConfig)
    limits: StateLimits = field(default_factory=StateLimits)
    telemetry: TelemetryConfig = field(default_factory=TelemetryConfig)
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)
    autopilot: AutopilotConfig = field(default_factory=AutopilotConfig)
    alignment: AlignmentConfig = field(default_factory=AlignmentConfig)
    accel_check: AccelCheckConfig = field(default_factory=AccelCheckConfig)
    instance: InstanceConfig = field(default_factory=InstanceConfig)

    def __post_init__(self) -> None:
        require(
            self.lead.source != "mavlink" or self.mavlink.lead_system is not None,
            "lead.source",
            "'mavlink' needs mavlink.lead_system (or use 'range')",
        )
        release = self.mavlink.peer_release_timeout
        require(
            release == 0 or release > self.failsafe.heartbeat_timeout,
            "mavlink.peer_release_timeout",
            f"must be 0 (never) or longer than failsafe.heartbeat_timeout "
            f"({self.failsafe.heartbeat_timeout:g} s), got {release:g}: a silent autopilot must "
            "stop the service (WAITING) before another may take its place",
        )
        require(
            self.failsafe.delivery_timeout >= 2 * self.control.period,
            "failsafe.delivery_timeout",
            f"must be at least two control periods ({2 * self.control.period:g} s)",
        )

    def warnings(self) -> list[str]:
        """What this valid configuration risks, logged at start: each line names the keys."""
        found = []
        if self.control.trigger == "lockstep":
            found.append(
                "control.trigger = lockstep: the loop runs on the vehicle's clock and "
                "steps only on new positions; for a lockstep SITL, never a vehicle"
            )
        if self.spacing.headway == 0 and self.spacing.standstill == 0:
            found.append(
                "spacing.headway and spacing.standstill are both 0: the desired gap is 0 at "
                "every speed (the paper's tracking of a virtual lead); a real lead ahead "
                "would be driven into"
            )
        return found

    def learning_fingerprint(self) -> str:
        """A hash of what gives learned state its meaning: both controllers and u_max."""
        relevant = {
            "controller": to_mapping(self.controller),
            "cruise": to_mapping(self.cruise),
            "u_max": self.actuator.u_max,
        }
        return hashlib.sha256(json.dumps(relevant, sort_keys=True).encode()).hexdigest()[:16]


def load_service_config(path: str | Path | None, overrides: list[str]) -> ServiceConfig:
    """Defaults, then the TOML file (if any), then overrides; ConfigError names the key."""
    data: dict[str, Any] = {}
    if path is not None:
        data = load_toml_text(read_config_text(path), str(path))
    return from_mapping(ServiceConfig, merge_overrides(data, overrides))
