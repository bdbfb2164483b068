"""The service's configuration: TOML file + `key=value` overrides, validated, errors naming the key."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from smlc_rover.core.acc import CruiseConfig
from smlc_rover.core.controller import ControllerConfig
from smlc_rover.core.estimator import EstimatorConfig
from smlc_rover.core.presets import headway_controller
from smlc_rover.core.spacing import SpacingPolicy
from smlc_rover.core.types import ActuatorConfig
from smlc_rover.mavlink import MavlinkSettings
from smlc_rover.settings import (
    ConfigError,
    from_mapping,
    load_toml_text,
    merge_overrides,
    require,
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
    """

    rate_hz: float = 100.0
    trigger: Literal["timer", "ego_position", "lockstep"] = "timer"
    slew_rate: float = 4.0
    enabled: bool = True

    def __post_init__(self) -> None:
        require(1.0 <= self.rate_hz <= 1000.0, "rate_hz", "must be in 1..1000 Hz")
        require(self.slew_rate >= 0, "slew_rate", "must be >= 0 throttle/s (0: no limit)")

    @property
    def period(self) -> float:
        """The control period [s]."""
        return 1.0 / self.rate_hz


@dataclass(frozen=True)
class LeadConfig:
    """Where the lead comes from: its own MAVLink messages (mavlink.lead_system) or the
    forward rangefinder's DISTANCE_SENSOR (the gap itself)."""

    source: Literal["mavlink", "range"] = "mavlink"


@dataclass(frozen=True)
class FailsafeConfig:
    """Timeouts [s]: ego state older than state_timeout -> FAILSAFE (throttle 0); a lead older
    than lead_timeout -> cruise; no vehicle heartbeat for heartbeat_timeout -> WAITING.
    FAILSAFE ends after recovery_steps good control steps in a row (no flapping).
    An ego sample whose position (speed) is more than position_jump m (speed_jump m/s)
    from the estimate's prediction is rejected; a stream of them fails the state."""

    state_timeout: float = 0.2
    lead_timeout: float = 0.5
    heartbeat_timeout: float = 3.0
    recovery_steps: int = 10
    position_jump: float = 2.0
    speed_jump: float = 5.0

    def __post_init__(self) -> None:
        for key in ("state_timeout", "lead_timeout", "heartbeat_timeout", "position_jump",
                    "speed_jump"):
            require(getattr(self, key) > 0, key, "must be > 0")
        require(self.recovery_steps >= 1, "recovery_steps", "must be >= 1")


@dataclass(frozen=True)
class TelemetryConfig:
    """Zenoh telemetry: key prefix and vehicle id (keys `{prefix}/{vehicle_id}/v1/...`),
    one sample every `decimation` steps, and an optional Zenoh JSON5 config file."""

    enabled: bool = True
    prefix: str = "smlc"
    vehicle_id: str = "rover1"
    decimation: int = 1
    zenoh_config: str | None = None

    def __post_init__(self) -> None:
        require(self.decimation >= 1, "decimation", "must be >= 1")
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
        require(self.period_s > 0, "period_s", "must be > 0 s")
        require(self.path is None or self.path != "", "path", "must be a file path (omit to disable)")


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
    controller: ControllerConfig = field(default_factory=headway_controller)
    cruise: CruiseConfig = field(default_factory=CruiseConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    failsafe: FailsafeConfig = field(default_factory=FailsafeConfig)
    telemetry: TelemetryConfig = field(default_factory=TelemetryConfig)
    checkpoint: CheckpointConfig = field(default_factory=CheckpointConfig)

    def __post_init__(self) -> None:
        require(self.lead.source != "mavlink" or self.mavlink.lead_system is not None,
                "lead.source", "'mavlink' needs mavlink.lead_system (or use 'range')")

    def learning_fingerprint(self) -> str:
        """A hash of what gives learned state its meaning: both controllers and u_max."""
        relevant = {"controller": to_mapping(self.controller), "cruise": to_mapping(self.cruise),
                    "u_max": self.actuator.u_max}
        return hashlib.sha256(json.dumps(relevant, sort_keys=True).encode()).hexdigest()[:16]


def load_service_config(path: str | Path | None, overrides: list[str]) -> ServiceConfig:
    """Defaults, then the TOML file (if any), then overrides; ConfigError names the key."""
    data: dict[str, Any] = {}
    if path is not None:
        try:
            text = Path(path).read_text()
        except OSError as exc:
            raise ConfigError(f"config file {path}: {exc.strerror}") from None
        data = load_toml_text(text, str(path))
    return from_mapping(ServiceConfig, merge_overrides(data, overrides))
