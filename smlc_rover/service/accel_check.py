"""Whether the ego accelerometer agrees with the rate of change of the ego speed.

The ego filter trusts its acceleration channel (estimator.ego.accel_std), and the jump gate
checks only position and speed: an accelerometer that reads 0, freezes at a value or reads
a constant far from the truth (all valid, finite, under limits.max_accel) would otherwise be
believed, and the spacing errors' derivatives, built on the ego acceleration, lose their
damping (a red-team run: throttle slamming between -1 and +1, the lead hit).

The check compares the two on the sender's clock. With LP the first-order low-pass of time
constant tau (`time_constant`), y = LP(speed) gives LP(d speed / dt) = (speed - y) / tau, so

    disagreement = LP(accel) - (speed - LP(speed)) / tau  =  LP(accel - d speed / dt)

without differentiating the speed sample by sample. Both low-passes start from a vehicle
at constant speed (LP(speed) = speed, LP(accel) = 0), so a vehicle already accelerating
when they start raises both terms alike; a gap of more than `time_constant` in either
channel starts them afresh. When |disagreement| exceeds `threshold` the accelerometer is
distrusted (the track leaves its channel out of the filter, which then estimates the
acceleration from position and speed) until |disagreement| has stayed within threshold / 2
for `hold` s. Each onset is counted; the service logs and publishes it.

Pure: sample times (the sender's clock) and values are passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from smlc_rover.settings import require_in


@dataclass(frozen=True)
class AccelCheckConfig:
    """The ego accelerometer's plausibility check (see the module docstring).

    threshold [m/s^2]: the |LP(accel - d speed/dt)| beyond which the accelerometer is left
    out of the ego estimate; time_constant [s]: the low-pass's; hold [s]: how long the
    disagreement must stay within threshold / 2 before it is trusted again.
    """

    enabled: bool = True
    threshold: float = 0.5
    time_constant: float = 0.5
    hold: float = 2.0

    def __post_init__(self) -> None:
        require_in(self.threshold, "threshold", 0.05, 100.0, "m/s^2")
        require_in(self.time_constant, "time_constant", 0.02, 10.0, "s")
        require_in(self.hold, "hold", 0.0, 600.0, "s")


class AccelCheck:
    """Compares one vehicle's accelerometer samples with its speed samples (module docstring)."""

    def __init__(self, config: AccelCheckConfig) -> None:
        self.config = config
        self.onsets = 0
        """Times the accelerometer became distrusted."""
        self.peak = 0.0
        """The largest |disagreement| of the latest distrust (0 before the first)."""
        self.reset()

    def reset(self) -> None:
        """Forget both channels' history and trust the accelerometer again (a restarted track)."""
        self.distrusted = False
        self.disagreement = 0.0
        self._speed: float | None = None  # newest speed sample
        self._speed_lp = 0.0
        self._speed_time: float | None = None
        self._accel_lp = 0.0
        self._accel_time: float | None = None
        self._agree_since: float | None = None

    @property
    def trusted(self) -> bool:
        """Whether the accelerometer may feed the estimate."""
        return not self.distrusted

    def _restart(self) -> None:
        """Both low-passes from a vehicle at constant speed; distrust (and its hold) carry on."""
        self._speed_lp = self._speed if self._speed is not None else 0.0
        self._accel_lp = 0.0
        self._agree_since = None

    def _alpha(self, dt: float) -> float:
        return -math.expm1(-dt / self.config.time_constant)

    def add_speed(self, time: float, speed: float) -> None:
        """A speed sample [m/s] stamped `time` (the sender's clock, s); non-finite ones are ignored."""
        if not self.config.enabled or not math.isfinite(speed):
            return
        last = self._speed_time
        dt = math.inf if last is None else time - last
        if -self.config.time_constant <= dt <= 0.0:
            return  # an older or repeated stamp (another message's clock): already covered
        self._speed_time, self._speed = time, speed
        if dt > self.config.time_constant or dt < 0.0:  # the first, a gap, or a sender's reboot
            self._restart()
            return
        self._speed_lp += self._alpha(dt) * (speed - self._speed_lp)

    def add_accel(self, time: float, accel: float) -> bool:
        """An accelerometer sample [m/s^2] stamped `time`; judge it. Whether it is trusted."""
        if not self.config.enabled or not math.isfinite(accel):
            return self.trusted
        last, tau = self._accel_time, self.config.time_constant
        dt = math.inf if last is None else time - last
        if -tau <= dt <= 0.0:
            return self.trusted  # an older or repeated stamp (HIGHRES_IMU's us beside SCALED_IMU's ms)
        self._accel_time = time
        speed_time = self._speed_time
        if dt > tau or dt < 0.0 or speed_time is None or abs(time - speed_time) > tau:
            self._restart()  # the first, a gap, a reboot, or no speed to judge it against
            return self.trusted
        self._accel_lp += self._alpha(dt) * (accel - self._accel_lp)
        assert self._speed is not None
        self.disagreement = self._accel_lp - (self._speed - self._speed_lp) / self.config.time_constant
        self._judge(time, abs(self.disagreement))
        return self.trusted

    def _judge(self, time: float, size: float) -> None:
        cfg = self.config
        if not self.distrusted:
            if size > cfg.threshold:
                self.distrusted, self.peak, self._agree_since = True, size, None
                self.onsets += 1
            return
        self.peak = max(self.peak, size)
        if size > cfg.threshold / 2:
            self._agree_since = None
        elif self._agree_since is None:
            self._agree_since = time
        if self._agree_since is not None and time - self._agree_since >= cfg.hold:
            self.distrusted, self._agree_since = False, None
