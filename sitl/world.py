"""The simulated world: the rover's plant, the lead, disturbance, sensor noise and sensor faults.

Pure (no sockets, no clocks): `step` advances one control period under a throttle
held constant, then measures once, so the noise sequence depends only on the seed
and the number of periods. The MAVLink endpoint and the ArduPilot JSON backend
both drive this object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sitl.config import NanSensor, VehicleConfig
from sitl.faults import SensorFaults
from smlc_rover.world.disturbance import Disturbance
from smlc_rover.world.noise import SnrNoise
from smlc_rover.world.plant import LongitudinalVehicle
from smlc_rover.world.scenarios import LeadState, LeadTrajectory

STOP_SPEED = 0.1
"""Below this speed [m/s] a braking vehicle is held at a standstill, as a friction brake does
(the brake force alone, -brake_gain v, would leave a creep against the disturbance)."""

Triple = tuple[float, float, float]
_EGO_CHANNELS: tuple[NanSensor, NanSensor, NanSensor] = ("position", "speed", "accel")


@dataclass(frozen=True, slots=True)
class Sample:
    """True and measured states at time t; NaN marks a failed sensor, lead_visible a dropout."""

    t: float
    ego: Triple
    lead: LeadState
    ego_measured: Triple
    lead_measured: tuple[float, float]
    range_measured: float
    lead_visible: bool
    throttle: float
    braking: bool

    @property
    def gap(self) -> float:
        """True bumper-to-bumper distance to the lead [m]."""
        return self.lead[0] - self.ego[0]


class World:
    """Plant + lead + disturbance + noise + sensor faults, stepped one control period at a time."""

    def __init__(
        self,
        vehicle: VehicleConfig,
        disturbance: Disturbance,
        lead: LeadTrajectory,
        ego_initial: tuple[float, ...],
        noise: SnrNoise,
        faults: SensorFaults,
        dt: float,
    ) -> None:
        self.vehicle = vehicle
        self.disturbance = disturbance
        self.lead = lead
        self.noise = noise
        self.faults = faults
        self.dt = dt
        self.plant = LongitudinalVehicle(vehicle, ego_initial)
        self.periods = 0
        self._t0 = 0.0
        self.sample = self._measure(0.0, 0.0, False)

    @property
    def t(self) -> float:
        """Simulation time [s] of the current period (periods * dt since the last `retime`)."""
        return self._t0 + self.periods * self.dt

    def retime(self, dt: float) -> None:
        """Step by `dt` from now on (ArduPilot moved its frame rate); t carries on from here."""
        if dt != self.dt:
            self._t0, self.periods, self.dt = self.t, 0, dt

    def set_vehicle(self, vehicle: VehicleConfig) -> None:
        """Change the vehicle's parameters from the next step on (mass, drag, tau, u_max...)."""
        self.plant.params = vehicle
        self.vehicle = vehicle

    def force(self, throttle: float, braking: bool) -> float:
        """The plant input [N]: throttle * u_max, or the brake's force opposing the speed."""
        u_max = self.vehicle.u_max
        if braking:
            return max(-u_max, min(u_max, -self.vehicle.brake_gain * self.plant.state[1]))
        return max(-1.0, min(1.0, throttle)) * u_max

    def step(self, throttle: float, braking: bool = False) -> Sample:
        """Advance one period with throttle in [-1, 1] (or the brake) held, and measure."""
        x, v, a = self.plant.state
        held = braking and v == 0.0 and a == 0.0
        if not held:
            u = self.force(throttle, braking)
            self.plant.advance(u, self.t, self.dt, self.disturbance, self.vehicle.substeps)
            x, v, _ = self.plant.state
            if braking and abs(v) < STOP_SPEED:
                self.plant.state = (x, 0.0, 0.0)
        self.periods += 1
        self.sample = self._measure(self.t, throttle, braking)
        return self.sample

    def _measure(self, t: float, throttle: float, braking: bool) -> Sample:
        """Sample the sensors once at time t, in a fixed channel order."""
        x, v, a = self.plant.state
        ego = (x, v, a)
        lead = self.lead.state(t)
        noise = self.noise
        if noise.snr_db is None:  # no noise: every apply would return its value, changing nothing
            x_m, v_m, a_m = ego
            rng, lead_measured = lead[0] - x, (lead[0], lead[1])
        else:
            x_m, v_m, a_m = (noise.apply(name, value) for name, value in zip(_EGO_CHANNELS, ego, strict=True))
            rng = noise.apply("range", lead[0] - x)
            lead_measured = (noise.apply("lead_position", lead[0]), noise.apply("lead_speed", lead[1]))
        failed = self.faults.failed(t)
        if failed is not None:
            x_m, v_m, a_m = (
                math.nan if name == failed else value
                for name, value in zip(_EGO_CHANNELS, (x_m, v_m, a_m), strict=True)
            )
            rng = math.nan if failed == "range" else rng
        return Sample(
            t=t,
            ego=ego,
            lead=lead,
            ego_measured=(x_m, v_m, a_m),
            lead_measured=lead_measured,
            range_measured=rng,
            lead_visible=self.faults.lead_visible(t),
            throttle=0.0 if braking else throttle,
            braking=braking,
        )
