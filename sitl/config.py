"""The emulator's typed configuration: embedded defaults, `config/sitl.toml`, `--set key=value`.

Every field is reachable with `--set section.key=value`; every error names its key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, ClassVar, Literal

from smlc_rover.settings import (
    from_mapping,
    load_toml_text,
    merge_overrides,
    read_config_text,
    require,
    require_in,
)
from smlc_rover.world.disturbance import Disturbance
from smlc_rover.world.plant import VehicleParams, require_plant

Window = tuple[float, float]
LOCKSTEP_SPIN_MAX_US = 100_000.0
"""The longest a lockstep wait may poll [us]: the endpoint's longest select (POLL_MAX)."""
TRUTH_BURST_MAX = 100
"""The most truth records held for one burst (~30 kB: well within one Zenoh batch)."""
NanSensor = Literal["none", "position", "speed", "accel", "range"]
StuckAccel = Literal["none", "zero", "frozen"]


@dataclass(frozen=True)
class VehicleConfig(VehicleParams):
    """The rover: the world's vehicle (paper Scenario 1 dynamics, full-scale force u_max [N],
    RK4 substeps) and its HOLD brake gain [N s/m]."""

    brake_gain: float = 22.5

    def __post_init__(self) -> None:
        super().__post_init__()
        require_plant(self)
        require_in(self.brake_gain, "brake_gain", 0.0, 10_000.0, "N s/m")


@dataclass(frozen=True)
class SensorConfig:
    """Measurement noise (SNR in dB, inf: none) and the forward range sensor's limits [m]."""

    INFINITE_ALLOWED: ClassVar[frozenset[str]] = frozenset({"snr_db"})
    snr_db: float = math.inf
    range_min: float = 0.0
    range_max: float = 40.0

    def __post_init__(self) -> None:
        require(
            0.0 <= self.range_min < self.range_max <= 655.0,
            "range_max",
            "need 0 <= range_min < range_max <= 655 m (DISTANCE_SENSOR is uint16 cm)",
        )


@dataclass(frozen=True)
class HomeConfig:
    """Where the straight track starts (deg, deg, m AMSL) and its heading (deg from north)."""

    lat: float = -35.363262
    lon: float = 149.165237
    alt: float = 584.0
    heading: float = 0.0

    def __post_init__(self) -> None:
        require(abs(self.lat) < 89.0, "lat", "must be within -89..89 deg")
        require(abs(self.lon) <= 180.0, "lon", "must be within -180..180 deg")


def _check_rates(obj: Any) -> None:
    for f in fields(obj):
        value = getattr(obj, f.name)
        require(math.isfinite(value) and value >= 0, f.name, "must be a rate >= 0 Hz (0: off)")


@dataclass(frozen=True)
class VehicleRates:
    """Stream rates [Hz] of the vehicle's messages, in emission order (0: off)."""

    heartbeat: float = 1.0
    sys_status: float = 1.0
    system_time: float = 1.0
    gps_global_origin: float = 1.0
    home_position: float = 0.0
    attitude: float = 100.0
    highres_imu: float = 100.0
    global_position_int: float = 100.0
    vfr_hud: float = 10.0
    distance_sensor: float = 100.0
    ekf_status_report: float = 0.0
    local_position_ned: float = 100.0

    def __post_init__(self) -> None:
        _check_rates(self)


@dataclass(frozen=True)
class LeadRates:
    """Stream rates [Hz] of the lead's messages, in emission order (0: off)."""

    heartbeat: float = 1.0
    global_position_int: float = 100.0
    follow_target: float = 0.0
    local_position_ned: float = 100.0

    def __post_init__(self) -> None:
        _check_rates(self)


@dataclass(frozen=True)
class LeadConfig:
    """The lead vehicle's MAVLink identity and stream rates."""

    sysid: int = 2
    compid: int = 1
    rates: LeadRates = field(default_factory=LeadRates)

    def __post_init__(self) -> None:
        require(2 <= self.sysid <= 254, "sysid", "must be in 2..254 (1 is the vehicle)")
        require(0 <= self.compid <= 255, "compid", "must be in 0..255")


@dataclass(frozen=True)
class LinkConfig:
    """MAVLink links (pymavlink connection strings) and who may drive the vehicle.

    A UDP link talks to one peer: the first sender of a valid message from gcs_sysid; a
    peer silent for peer_release_timeout s is released (0: never; else 1..3600 s).
    override_timeout is RC_OVERRIDE_TIME (docs/hardening.md: its safe value on a rover).
    """

    mavlink: tuple[str, ...] = ("udpin:127.0.0.1:14550", "udpout:127.0.0.1:14551")
    gcs_sysid: int = 255
    sysid_enforce: bool = True
    throttle_channel: int = 3
    override_timeout: float = 3.0
    signing_key: str = ""
    peer_release_timeout: float = 10.0

    def __post_init__(self) -> None:
        require(len(self.mavlink) >= 1, "mavlink", "needs at least one connection string")
        require(1 <= self.gcs_sysid <= 255, "gcs_sysid", "must be in 1..255")
        require(1 <= self.throttle_channel <= 18, "throttle_channel", "must be in 1..18")
        require_in(self.override_timeout, "override_timeout", 0.1, 120.0, "s")
        require(
            self.peer_release_timeout == 0 or 1.0 <= self.peer_release_timeout <= 3600.0,
            "peer_release_timeout",
            "must be 0 (never) or in 1..3600 s",
        )


@dataclass(frozen=True)
class ClockConfig:
    """Control period [s], real-time speed-up, lockstep, its dead-peer timeout and re-send
    interval [wall s], the controller's link (index in link.mavlink; -1: the first to
    acknowledge), how long a lockstep wait polls before it sleeps [us] (spin_wait; 0: never,
    and never in real time), duration [s] (see sitl.clock for the lockstep protocol)."""

    dt: float = 0.01
    speedup: float = 1.0
    lockstep: bool = False
    lockstep_timeout: float = 10.0
    lockstep_resend: float = 0.5
    lockstep_link: int = -1
    lockstep_spin_us: float = 200.0
    duration: float = 0.0

    def __post_init__(self) -> None:
        require(0 < self.dt <= 1.0, "dt", "must be in (0, 1] s")
        require(self.speedup > 0 and math.isfinite(self.speedup), "speedup", "must be > 0")
        require(0 <= self.lockstep_timeout < math.inf, "lockstep_timeout", "must be >= 0 s (0: wait forever)")
        require(0 < self.lockstep_resend < math.inf, "lockstep_resend", "must be > 0 s")
        require(
            -1 <= self.lockstep_link < 64,
            "lockstep_link",
            "must be the index of a link.mavlink entry, or -1 (the first to acknowledge)",
        )
        require(
            0 <= self.lockstep_spin_us <= LOCKSTEP_SPIN_MAX_US,
            "lockstep_spin_us",
            f"must be in 0..{LOCKSTEP_SPIN_MAX_US:g} us (0: sleep at once)",
        )
        require(self.duration >= 0, "duration", "must be >= 0 s (0: run until stopped)")


def _check_windows(key: str, windows: tuple[Window, ...]) -> None:
    for start, end in windows:
        require(0 <= start < end, key, f"window [{start}, {end}] needs 0 <= start < end")


@dataclass(frozen=True)
class FaultConfig:
    """Injected faults; windows are [start, end) in simulation seconds."""

    drop_probability: float = 0.0
    latency: float = 0.0
    outages: tuple[Window, ...] = ()
    lead_dropouts: tuple[Window, ...] = ()
    nan_sensor: NanSensor = "none"
    nan_windows: tuple[Window, ...] = ()
    stuck_accel: StuckAccel = "none"
    stuck_accel_windows: tuple[Window, ...] = ()

    def __post_init__(self) -> None:
        require(0.0 <= self.drop_probability <= 1.0, "drop_probability", "must be in [0, 1]")
        require(0.0 <= self.latency <= 10.0, "latency", "must be in [0, 10] s")
        for key in ("outages", "lead_dropouts", "nan_windows", "stuck_accel_windows"):
            _check_windows(key, getattr(self, key))


ArdupilotStart = Literal["throttle", "immediately"]


@dataclass(frozen=True)
class ArdupilotConfig:
    """ArduPilot SITL's JSON physics backend (`--ardupilot-json`): socket, throttle servo, start.

    The scenario waits at t = 0 (ego parked, lead at its start) until ArduPilot's throttle
    output first leaves neutral, or `start_timeout` physics seconds (0: wait for the
    throttle), unless `start` is "immediately". `lead_links` carry the lead's own MAVLink
    system; `rc_neutral` sends RC channels 1-4 at 1500 us (a transmitter at rest).
    """

    enabled: bool = False
    address: str = "127.0.0.1"
    port: int = 9002
    throttle_channel: int = 3
    start: ArdupilotStart = "throttle"
    start_timeout: float = 30.0
    rc_neutral: bool = True
    lead_links: tuple[str, ...] = ("udpin:127.0.0.1:14560",)

    def __post_init__(self) -> None:
        require(0 <= self.port <= 65535, "port", "must be in 0..65535 (0: any free port)")
        require(1 <= self.throttle_channel <= 32, "throttle_channel", "must be a servo output in 1..32")
        require(
            math.isfinite(self.start_timeout) and self.start_timeout >= 0,
            "start_timeout",
            "must be >= 0 s (0: wait for the throttle)",
        )


ProfileKind = Literal["ideal", "autopilot"]


@dataclass(frozen=True)
class ProfileConfig:
    """How the MAVLink endpoint's vehicle reports its state (sitl.profile): "ideal" as the
    world measures it, or "autopilot" as ArduPilot Rover SITL was measured to (defaults:
    docs/ardupilot.md): lagged, its speed offset, GPS-like slow errors, an unhealthy boot."""

    kind: ProfileKind = "ideal"
    estimate_lag: float = 0.056
    speed_offset: float = -0.022
    position_noise: float = 0.0055
    noise_tau: float = 4.0
    speed_noise: float = 0.006
    speed_noise_tau: float = 3.0
    accel_noise: float = 0.05
    period_skip: float = 0.15
    boot_s: float = 0.0

    def __post_init__(self) -> None:
        require(0.0 <= self.estimate_lag <= 1.0, "estimate_lag", "must be in 0..1 s")
        require(0.0 <= self.period_skip <= 0.9, "period_skip", "must be in 0..0.9")
        require(abs(self.speed_offset) <= 1.0, "speed_offset", "must be in -1..1 m/s")
        for key in ("position_noise", "speed_noise", "accel_noise", "boot_s"):
            require(
                math.isfinite(getattr(self, key)) and getattr(self, key) >= 0, key, "must be finite and >= 0"
            )
        for key in ("noise_tau", "speed_noise_tau"):
            require(0.01 <= getattr(self, key) <= 100.0, key, "must be in 0.01..100 s")


@dataclass(frozen=True)
class TruthConfig:
    """The true state on Zenoh (sitl.truth): key `{prefix}/{vehicle_id}/v1/truth`, a record
    every `period` scenario seconds, put `burst` at a time, from a peer with these
    listen/connect endpoints."""

    enabled: bool = False
    prefix: str = "smlc"
    vehicle_id: str = "rover1"
    period: float = 0.01
    burst: int = 1
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ("tcp/127.0.0.1:7447",)

    def __post_init__(self) -> None:
        require(self.period > 0, "period", "must be > 0 s")
        require(1 <= self.burst <= TRUTH_BURST_MAX, "burst", f"must be in 1..{TRUTH_BURST_MAX} records")


@dataclass(frozen=True)
class SitlConfig:
    """Everything `smlc-sitl` runs with; `config/sitl.toml` ships these defaults."""

    scenario: str = "paper-acc"
    lead_csv: str = ""
    seed: int = 0
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    disturbance: Disturbance = field(default_factory=Disturbance)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    home: HomeConfig = field(default_factory=HomeConfig)
    rates: VehicleRates = field(default_factory=VehicleRates)
    lead: LeadConfig = field(default_factory=LeadConfig)
    link: LinkConfig = field(default_factory=LinkConfig)
    clock: ClockConfig = field(default_factory=ClockConfig)
    faults: FaultConfig = field(default_factory=FaultConfig)
    ardupilot: ArdupilotConfig = field(default_factory=ArdupilotConfig)
    truth: TruthConfig = field(default_factory=TruthConfig)
    profile: ProfileConfig = field(default_factory=ProfileConfig)

    def __post_init__(self) -> None:
        require(
            self.lead.sysid != self.link.gcs_sysid,
            "lead.sysid",
            f"must differ from link.gcs_sysid ({self.link.gcs_sysid})",
        )
        paced = self.ardupilot.enabled and (self.clock.lockstep or self.clock.speedup != 1.0)
        require(
            not paced,
            "clock",
            "ArduPilot paces the JSON backend (use its --speedup, "
            "SIM_SPEEDUP); drop --lockstep and --speedup with --ardupilot-json",
        )
        require(
            self.clock.lockstep_link < len(self.link.mavlink),
            "clock.lockstep_link",
            f"{self.clock.lockstep_link} is not an index of link.mavlink ({len(self.link.mavlink)} links)",
        )


def load_config(path: Path | None = None, overrides: list[str] | None = None) -> SitlConfig:
    """The embedded defaults, updated from a TOML file and then from `key=value` overrides."""
    data: dict[str, Any] = {}
    if path is not None:
        data = load_toml_text(read_config_text(path), str(path))
    return from_mapping(SitlConfig, merge_overrides(data, overrides or []))
