"""The wrist F/T sensor's signal path: tare, optional first-order IIR low-pass (the filter the
original code actually ran, pivot.md 4.5), optional seeded uniform noise (pivot.md 4.6), and
the rotation into the world frame (pivot.md 4.2)."""

from __future__ import annotations

import numpy as np


class WrenchPipeline:
    """Raw wrench (sensor frame, pivot.md 4.3 sign) -> tared -> filtered -> noisy.

    iir: (b0, b1, a1) of y[n] = b0 x[n] + b1 x[n-1] + a1 y[n-1], run at the control rate;
        None = no filter. The state starts at zero after the tare, like the original.
    noise_force_N / noise_moment_Nm: half-widths of uniform noise added per sample, drawn
        from numpy's PCG64 seeded with `seed` (the original drew it from the wall clock)."""

    def __init__(self, iir: tuple[float, float, float] | None = None, noise_force_N: float = 0.0,
                 noise_moment_Nm: float = 0.0, seed: int = 0):
        self.iir = iir
        self.noise = np.array([noise_force_N] * 3 + [noise_moment_Nm] * 3)
        self._noisy = bool(np.any(self.noise > 0))
        self.rng = np.random.default_rng(seed)
        self.offset = np.zeros(6)
        self._x1 = np.zeros(6)
        self._y1 = np.zeros(6)
        self.wrench_sensor = np.zeros(6)
        self.wrench_world = np.zeros(6)

    def tare(self, raw: np.ndarray) -> None:
        """Take `raw` as the zero of the sensor; reset the filter state."""
        self.offset = np.asarray(raw, dtype=float).copy()
        self._x1[:] = 0.0
        self._y1[:] = 0.0

    def update(self, raw: np.ndarray, R_world_sensor: np.ndarray) -> None:
        x = np.asarray(raw, dtype=float) - self.offset
        if self.iir is not None:
            b0, b1, a1 = self.iir
            y = b0 * x + b1 * self._x1 + a1 * self._y1
            self._x1, self._y1 = x, y
        else:
            y = x
        if self._noisy:
            y = y + self.rng.uniform(-1.0, 1.0, 6) * self.noise
        self.wrench_sensor = y
        self.wrench_world = (R_world_sensor @ y.reshape(2, 3).T).T.ravel()
