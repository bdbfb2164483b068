"""What an ArduPilot-like autopilot reports of the true state: the MAVLink endpoint's profile.

The ideal profile reports the world's measurement as it is (the paper's reproduction).
The `autopilot` profile reports what ArduPilot Rover SITL was measured to report against
the truth channel (docs/ardupilot.md): its position and speed estimate trail the truth by
`estimate_lag` s, its speed reads `speed_offset` m/s off the truth, its position and speed
wander with GPS-like Gauss-Markov errors (`position_noise` m over `noise_tau` s,
`speed_noise` m/s over `speed_noise_tau` s), its IMU acceleration carries white noise,
it sends nothing in a period with probability `period_skip` (ArduPilot's positions came 10,
20 and 30 ms apart; what is due goes out in the next period), and for `boot_s` s after the
start its EKF reports no position solution and its heartbeat says MAV_STATE_CRITICAL.
Seeded: a run repeats.
"""

from __future__ import annotations

import math
import random
from bisect import bisect_left
from collections import deque
from dataclasses import replace

from sitl.config import ProfileConfig
from sitl.world import Sample

EKF_HEALTHY = 0x33F
"""EKF_STATUS_REPORT flags ArduPilot reported once EKF3 used GPS (attitude, velocities,
positions, predicted positions)."""
EKF_BOOTING = 0xA7
"""Its flags before (attitude, horizontal and vertical velocity, vertical position, const pos)."""
MAV_STATE_CRITICAL = 5


class AutopilotProfile:
    """Turns each period's sample into what the profile's autopilot would report."""

    def __init__(self, config: ProfileConfig, seed: int) -> None:
        self.config = config
        self._seed = seed
        self.reset()

    def reset(self) -> None:
        """Forget the history (the world restarted)."""
        self._rng = random.Random(self._seed)
        self._skips = random.Random(self._seed + 1)  # apart: skipping leaves the noise as it is
        self._skip: tuple[float, bool] | None = None
        self._history: deque[tuple[float, tuple[float, float, float]]] = deque()
        self._wander = 0.0
        self._speed_wander = 0.0
        self._cached: tuple[float, Sample] | None = None

    @property
    def ideal(self) -> bool:
        """True when the sample is reported as it is."""
        return self.config.kind == "ideal"

    def observe(self, sample: Sample) -> Sample:
        """The sample with the ego measurement as the profile's autopilot reports it."""
        if self.ideal:
            return sample
        if self._cached is not None and self._cached[0] == sample.t:
            return self._cached[1]
        cfg, rng = self.config, self._rng
        self._history.append((sample.t, sample.ego))
        while len(self._history) > 2 and self._history[1][0] <= sample.t - cfg.estimate_lag:
            self._history.popleft()
        x, v, _ = self._lagged(sample.t - cfg.estimate_lag)
        dt = self._history[-1][0] - self._history[-2][0] if len(self._history) > 1 else 0.0
        self._wander = self._gauss_markov(self._wander, dt, cfg.noise_tau, cfg.position_noise)
        self._speed_wander = self._gauss_markov(self._speed_wander, dt, cfg.speed_noise_tau, cfg.speed_noise)
        measured = (
            x + self._wander,
            v + cfg.speed_offset + self._speed_wander,
            sample.ego[2] + rng.gauss(0.0, cfg.accel_noise),
        )
        x_m, v_m, a_m = (
            m if math.isfinite(o) else o  # a NaN fault stays a NaN
            for m, o in zip(measured, sample.ego_measured, strict=True)
        )
        measured = (x_m, v_m, a_m)
        reported = replace(sample, ego_measured=measured)
        self._cached = (sample.t, reported)
        return reported

    def _gauss_markov(self, value: float, dt: float, tau: float, std: float) -> float:
        """One step of dt of a first-order Gauss-Markov error of stationary std `std`."""
        keep = math.exp(-dt / tau)
        return keep * value + math.sqrt(1 - keep * keep) * self._rng.gauss(0.0, std)

    def _lagged(self, t: float) -> tuple[float, float, float]:
        """The true ego state at time t, interpolated in the history (its oldest before it)."""
        times = [h[0] for h in self._history]
        i = bisect_left(times, t)
        if i == 0:
            return self._history[0][1]
        if i >= len(times):
            return self._history[-1][1]
        (t0, s0), (t1, s1) = self._history[i - 1], self._history[i]
        w = (t - t0) / (t1 - t0)
        return tuple(a + w * (b - a) for a, b in zip(s0, s1, strict=True))  # type: ignore[return-value]

    def skips_period(self, t: float) -> bool:
        """Whether the autopilot sends nothing in the period at t (drawn once per t)."""
        if self.ideal or self.config.period_skip <= 0:
            return False
        if self._skip is None or self._skip[0] != t:
            self._skip = (t, self._skips.random() < self.config.period_skip)
        return self._skip[1]

    def health(self, t: float) -> tuple[int, int | None]:
        """(EKF_STATUS_REPORT flags, heartbeat system_status override or None) at time t."""
        if not self.ideal and t < self.config.boot_s:
            return EKF_BOOTING, MAV_STATE_CRITICAL
        return EKF_HEALTHY, None
