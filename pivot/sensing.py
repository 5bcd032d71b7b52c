"""The wrench the automaton sees: low-pass filter plus optional seeded noise (pivot.md §4.5-4.6).

The filter runs per control cycle on the raw sensor-frame wrench (six axes at once), with its
state starting at zero like the original (so the first samples rise from 0: 0.0373, 0.1849,
… for a constant input with the as-coded filter). Noise, when enabled, is i.i.d. uniform per
cycle and axis from a seeded generator (pivot.md §10.7), not the original's per-second
``srand(time(NULL))``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.signal import lfilter


class WrenchFilter:
    """Per-sample IIR filter ``(b, a)`` over the six wrench axes, zero initial state."""

    def __init__(self, b: Sequence[float], a: Sequence[float]):
        self.b = np.asarray(b, float)
        self.a = np.asarray(a, float)
        if self.a.ndim != 1 or self.b.ndim != 1 or self.a.size == 0 or self.a[0] == 0:
            raise ValueError(f"filter_ba: invalid filter coefficients b={b}, a={a}")
        self._order = max(self.a.size, self.b.size) - 1
        self.reset()

    def reset(self) -> None:
        self._zi = np.zeros((self._order, 6))

    def update(self, wrench_raw: np.ndarray) -> np.ndarray:
        x = np.asarray(wrench_raw, float).reshape(1, 6)
        if not np.all(np.isfinite(x)):
            # Keep the state clean: a NaN would poison every later sample. The caller aborts.
            return np.full(6, np.nan)
        y, self._zi = lfilter(self.b, self.a, x, axis=0, zi=self._zi)
        return y[0]


class UniformWrenchNoise:
    """Seeded uniform noise: forces ±force_N, moments ±moment_Nm (both may be 0 = off)."""

    def __init__(self, seed: int, force_N: float, moment_Nm: float):
        if force_N < 0 or moment_Nm < 0:
            raise ValueError("force_noise_N/moment_noise_Nm: must be >= 0")
        self.bounds = np.array([force_N] * 3 + [moment_Nm] * 3)
        self.rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0xF7]))

    def sample(self) -> np.ndarray:
        if not self.bounds.any():
            return np.zeros(6)
        return self.rng.uniform(-1.0, 1.0, 6) * self.bounds
