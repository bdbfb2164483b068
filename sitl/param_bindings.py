"""The emulator's parameters, bound to the live world, autopilot, link policy, faults, counters.

ArduPilot's names where ArduPilot has the setting (RCMAP_THROTTLE, RC_OVERRIDE_TIME,
SYSID_MYGCS, SYSID_ENFORCE, SYSID_THISMAV), SIM_* for the simulation, STAT_* for the
read-only counters of ignored input. Fault durations (SIM_OUTAGE, SIM_LEAD_DROP,
SIM_NAN_TIME) start a fault of that many seconds at the next period (so the reply
still gets out) and read back the seconds left.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING

from sitl.counters import PARAM_NAMES
from sitl.faults import NAN_SENSORS, Windows
from sitl.params import Param, ParamTable
from smlc_rover.settings import ConfigError

if TYPE_CHECKING:
    from sitl.autopilot import Autopilot
    from sitl.counters import InputCounters
    from sitl.faults import LinkFaults
    from sitl.handlers import InputPolicy
    from sitl.world import World

Setter = Callable[[float], None]
FORCE_MAX = 1000.0
"""The largest disturbance force [N] a parameter may set (the rover's u_max is 18 N)."""
FAULT_MAX = 3600.0
"""The longest fault window [s] one PARAM_SET may start (1e38 would make the SITL deaf for good)."""
OVERRIDE_TIME_MIN, OVERRIDE_TIME_MAX = 0.1, 120.0
"""RC_OVERRIDE_TIME range [s], ArduPilot's upper bound (link.override_timeout likewise; default 3 s)."""


def _checked(ok: Callable[[float], bool], what: str, apply: Setter) -> Setter:
    """A setter that refuses values failing `ok` with a ConfigError saying `what`."""

    def setter(value: float) -> None:
        if not ok(value):
            raise ConfigError(f"{value:g} refused: {what}")
        apply(value)

    return setter


def _vehicle_params(world: World) -> list[Param]:
    def field(name: str, key: str, cast: type = float) -> Param:
        def apply(v: float) -> None:
            world.set_vehicle(replace(world.vehicle, **{key: cast(v)}))

        return Param(name, lambda: float(getattr(world.vehicle, key)), apply, cast is int)

    return [
        field("SIM_MASS", "mass"),
        field("SIM_DRAG", "drag"),
        field("SIM_TAU", "tau"),
        field("SIM_UMAX", "u_max"),
        field("SIM_BRAKE_GAIN", "brake_gain"),
        field("SIM_SUBSTEPS", "substeps", int),
    ]


def _disturbance_params(world: World) -> list[Param]:
    def field(name: str, key: str, low: float, high: float) -> Param:
        def apply(v: float) -> None:
            world.disturbance = replace(world.disturbance, **{key: v})

        return Param(name, lambda: getattr(world.disturbance, key), apply, low=low, high=high)

    return [
        field("SIM_DIST_OFS", "offset", -FORCE_MAX, FORCE_MAX),
        field("SIM_DIST_AMP", "amplitude", 0.0, FORCE_MAX),
        field("SIM_DIST_FREQ", "frequency", 0.0, 1000.0),
        field("SIM_DIST_PHASE", "phase", -1000.0, 1000.0),
        field("SIM_DIST_STEP_T", "step_time", -1.0, 1e6),  # < 0: no step
        field("SIM_DIST_STEP", "step_size", -FORCE_MAX, FORCE_MAX),
    ]


def _fault_params(world: World, links: LinkFaults) -> list[Param]:
    sensors = world.faults

    def window(name: str, windows: Windows) -> Param:
        def apply(v: float) -> None:
            windows.add(world.t + world.dt, v)

        return Param(name, lambda: windows.remaining(world.t + world.dt), apply, low=0.0, high=FAULT_MAX)

    def set_nan_sensor(v: float) -> None:
        sensors.nan_sensor = NAN_SENSORS[int(v)]

    def set_snr(v: float) -> None:
        world.noise.set_snr(None if math.isinf(v) else v)

    return [
        Param(
            "SIM_SNR_DB",
            lambda: math.inf if world.noise.snr_db is None else world.noise.snr_db,
            set_snr,
            allow_inf=True,
            low=-100.0,
            high=200.0,
        ),
        Param(
            "SIM_DROP_PROB",
            lambda: links.drop_probability,
            _checked(
                lambda v: 0 <= v <= 1, "must be in [0, 1]", lambda v: setattr(links, "drop_probability", v)
            ),
        ),
        Param(
            "SIM_LATENCY",
            lambda: links.latency,
            _checked(lambda v: 0 <= v <= 10, "must be in [0, 10] s", lambda v: setattr(links, "latency", v)),
        ),
        window("SIM_OUTAGE", links.outages),
        window("SIM_LEAD_DROP", sensors.lead_dropouts),
        Param(
            "SIM_NAN_SENSOR",
            lambda: float(NAN_SENSORS.index(sensors.nan_sensor)),
            _checked(
                lambda v: 0 <= v < len(NAN_SENSORS),
                "0 none, 1 position, 2 speed, 3 accel, 4 range",
                set_nan_sensor,
            ),
            integer=True,
        ),
        window("SIM_NAN_TIME", sensors.nan_windows),
    ]


def _link_params(policy: InputPolicy, autopilot: Autopilot, sysid: int) -> list[Param]:
    def integer(name: str, key: str, lo: int, hi: int) -> Param:
        return Param(
            name,
            lambda: float(getattr(policy, key)),
            _checked(
                lambda v: lo <= v <= hi, f"must be in {lo}..{hi}", lambda v: setattr(policy, key, int(v))
            ),
            integer=True,
        )

    return [
        integer("RCMAP_THROTTLE", "throttle_channel", 1, 18),
        Param(
            "RC_OVERRIDE_TIME",
            lambda: autopilot.override_timeout,
            lambda v: setattr(autopilot, "override_timeout", v),
            low=OVERRIDE_TIME_MIN,
            high=OVERRIDE_TIME_MAX,
        ),
        integer("SYSID_MYGCS", "gcs_sysid", 1, 255),
        integer("SYSID_ENFORCE", "sysid_enforce", 0, 1),
        Param("SYSID_THISMAV", lambda: float(sysid), integer=True),
    ]


def _counter_params(counters: InputCounters) -> list[Param]:
    def reader(key: str) -> Callable[[], float]:
        return lambda: float(getattr(counters, key))

    return [Param(name, reader(key), integer=True) for key, name in PARAM_NAMES.items()]


def vehicle_params(
    world: World,
    link_faults: LinkFaults,
    policy: InputPolicy,
    autopilot: Autopilot,
    counters: InputCounters,
    sysid: int,
) -> ParamTable:
    """The vehicle's parameter table, bound to these live objects (system id `sysid`)."""
    return ParamTable(
        _vehicle_params(world)
        + _disturbance_params(world)
        + _fault_params(world, link_faults)
        + _link_params(policy, autopilot, sysid)
        + _counter_params(counters)
    )


def lead_params(sysid: int) -> ParamTable:
    """The lead's table: only its read-only system id, so ground stations finish loading."""
    return ParamTable([Param("SYSID_THISMAV", lambda: float(sysid), integer=True)])
