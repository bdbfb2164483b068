"""Pure encoders of what the service sends: throttle as MANUAL_CONTROL or RC override fields.

Project throttle convention: throttle in [-1, 1], negative = reverse/brake, 0 = none.

Checked in ArduPilot's sources:
- Rover maps MANUAL_CONTROL y to steering and z to throttle, each over the channel's
  RCn_MIN..RCn_MAX as radio_min + (radio_max - radio_min) * (value + 1000) / 2000
  (GCS_MAVLINK_Rover::handle_manual_control_axes in Rover/GCS_MAVLink_Rover.cpp, and
  GCS_MAVLINK::manual_override in libraries/GCS_MAVLink/GCS_Common.cpp); x and r are not
  used by Rover. An axis of INT16_MAX sets override value 0, which releases that channel's
  override (RC_Channel::has_override is false for 0).
- The throttle input is then read around RCn_TRIM with a dead zone RCn_DZ
  (RC_Channel::pwm_to_angle_dz_trim): set RCn_TRIM to the middle of RCn_MIN..RCn_MAX and
  RCn_DZ to 0 for z = 0 / PWM = trim to mean exactly zero throttle.
- RC_CHANNELS_OVERRIDE: channels 1..8 take UINT16_MAX as "ignore" and 0 as "release";
  channels 9..18 take 0 or UINT16_MAX as "ignore" and UINT16_MAX-1 as "release"
  (common.xml, and GCS_MAVLINK::handle_rc_channels_override in GCS_Common.cpp).
"""

from __future__ import annotations

import math

INT16_MAX = 32767
UINT16_MAX = 65535
RC_CHANNELS = 18
_FIRST_EXTENSION_CHANNEL = 9


def clip_throttle(throttle: float) -> float:
    """Throttle clipped to [-1, 1]; a non-finite throttle becomes 0 (the safe command)."""
    if not math.isfinite(throttle):
        return 0.0
    return min(1.0, max(-1.0, throttle))


def manual_control_z(throttle: float) -> int:
    """MANUAL_CONTROL.z for a throttle: round(throttle * 1000) within -1000..1000."""
    return round(clip_throttle(throttle) * 1000)


def rc_pwm(throttle: float, pwm_min: int, pwm_trim: int, pwm_max: int) -> int:
    """RC PWM for a throttle, linear on each side of trim, as ArduPilot reads it back."""
    t = clip_throttle(throttle)
    span = (pwm_max - pwm_trim) if t >= 0 else (pwm_trim - pwm_min)
    return round(pwm_trim + t * span)


def _ignore(channel: int) -> int:
    """The "leave this channel alone" value of RC_CHANNELS_OVERRIDE for a 1-based channel."""
    return UINT16_MAX if channel < _FIRST_EXTENSION_CHANNEL else 0


def _release(channel: int) -> int:
    """The "give this channel back to the RC radio" value for a 1-based channel."""
    return 0 if channel < _FIRST_EXTENSION_CHANNEL else UINT16_MAX - 1


def rc_override_channels(channel: int, pwm: int | None) -> list[int]:
    """The 18 chanN_raw values overriding only `channel` with `pwm` (None = release it)."""
    if not 1 <= channel <= RC_CHANNELS:
        raise ValueError(f"rc_throttle_channel {channel} is not in 1..{RC_CHANNELS}")
    values = [_ignore(c) for c in range(1, RC_CHANNELS + 1)]
    values[channel - 1] = _release(channel) if pwm is None else pwm
    return values


def interval_us(message_id: int, rate_hz: float) -> int:
    """MAV_CMD_SET_MESSAGE_INTERVAL param2 [us] for a rate > 0 Hz."""
    if not math.isfinite(rate_hz) or rate_hz <= 0:
        raise ValueError(f"message {message_id}: rate {rate_hz} Hz must be finite and > 0")
    return max(1, round(1e6 / rate_hz))
