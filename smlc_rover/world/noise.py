"""Sensor noise given as a signal-to-noise ratio in dB, as the paper's Scenario 2.

The paper states "SNR = 50 dB" without saying which signal power it refers to;
MATLAB's awgn(x, snr, 'measured') uses the power of the whole signal. A causal
emulator cannot see the future, so here the reference power of each channel is
its running mean square since the start: noise std = rms_so_far / 10^(snr/20).
"""

from __future__ import annotations

import math
import random


class SnrNoise:
    """Additive white Gaussian noise per named channel at a fixed SNR (None: no noise)."""

    def __init__(self, snr_db: float | None, seed: int) -> None:
        self.snr_db = snr_db
        self._rng = random.Random(seed)
        self._power: dict[str, tuple[float, int]] = {}
        self._ratio = 0.0 if snr_db is None else 10.0 ** (-snr_db / 20.0)

    def set_snr(self, snr_db: float | None) -> None:
        """Change the SNR at run time (None switches the noise off)."""
        self.snr_db = snr_db
        self._ratio = 0.0 if snr_db is None else 10.0 ** (-snr_db / 20.0)

    def apply(self, channel: str, value: float) -> float:
        """The measured value of `channel`: the true value plus noise at the configured SNR.

        The reference power is the channel's mean square since the noise was switched on.
        """
        if self._ratio == 0.0 or not math.isfinite(value):
            return value
        total, count = self._power.get(channel, (0.0, 0))
        total += value * value
        count += 1
        self._power[channel] = (total, count)
        return value + self._rng.gauss(0.0, math.sqrt(total / count) * self._ratio)
