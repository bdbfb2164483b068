"""The autopilot's rules for arming, modes and throttle, with ArduPilot Rover's semantics.

Pure: the caller passes simulation time. Throttle from MAVLink is an RC override of
the throttle channel: accepted only in MANUAL while armed; it lapses after the
override timeout (throttle 0, as with no RC radio). HOLD and GUIDED brake to a stop
(no guided targets are emulated); so does a disarmed rover, and it stays put: a parked
vehicle must not roll away under the scenario's disturbance (a real rover's motors hold
it, ArduPilot outputs no throttle while disarmed).
"""

from __future__ import annotations

MANUAL, HOLD, GUIDED = 0, 4, 15
MODE_NAMES = {MANUAL: "MANUAL", HOLD: "HOLD", GUIDED: "GUIDED"}

PWM_TRIM, PWM_SPAN = 1500, 500


def pwm_to_throttle(pwm: int) -> float:
    """Throttle in [-1, 1] of an RC PWM value: 1000 -> -1, 1500 -> 0, 2000 -> +1."""
    return max(-1.0, min(1.0, (pwm - PWM_TRIM) / PWM_SPAN))


def manual_z_to_throttle(z: int) -> float:
    """Throttle in [-1, 1] of MANUAL_CONTROL.z (-1000..1000), mapped over PWM 1000..2000."""
    return max(-1.0, min(1.0, z / 1000.0))


class Autopilot:
    """Armed state, mode and the throttle override; `events` collects STATUSTEXT lines."""

    def __init__(self, override_timeout: float) -> None:
        self.armed = False
        self.mode = MANUAL
        self.override_timeout = override_timeout
        self.events: list[str] = []
        self._override: float | None = None
        self._override_time = 0.0

    @property
    def mode_name(self) -> str:
        """The mode's ArduPilot Rover name."""
        return MODE_NAMES[self.mode]

    @property
    def override(self) -> float | None:
        """The throttle override in force (None: none)."""
        return self._override

    def set_armed(self, armed: bool) -> None:
        """Arm or disarm; disarming drops the override."""
        if armed != self.armed:
            self.armed = armed
            self.events.append("Armed" if armed else "Disarmed")
        if not armed:
            self._override = None

    def set_mode(self, mode: int) -> bool:
        """Switch to an emulated mode (MANUAL, HOLD, GUIDED); False for any other number."""
        if mode not in MODE_NAMES:
            self.events.append(f"Mode {mode} is not emulated (MANUAL 0, HOLD 4, GUIDED 15)")
            return False
        if mode != self.mode:
            self.mode = mode
            self._override = None
            self.events.append(f"Mode {self.mode_name}")
        return True

    def throttle_input(self, throttle: float | None, now: float) -> bool:
        """Apply a throttle override (None releases it); False if refused (disarmed, not MANUAL)."""
        if not self.armed or self.mode != MANUAL:
            return False
        self._override = throttle
        self._override_time = now
        return True

    def output(self, now: float) -> tuple[float, bool]:
        """(throttle, braking) for the period starting at `now`, lapsing a stale override."""
        if not self.armed or self.mode != MANUAL:
            return 0.0, True
        if self._override is not None and now - self._override_time > self.override_timeout:
            self._override = None
            self.events.append(f"Throttle override timed out after {self.override_timeout:g} s: throttle 0")
        return (self._override or 0.0), False
