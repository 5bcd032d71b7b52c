"""Signals of spec §10 (worked examples A and B) shared by the rcbht layer tests."""

from __future__ import annotations

import numpy as np
import pytest

_N = [0.998, 1.002] * 5  # one table row of alternating noise

# Tables of spec §10.1 and §10.5, ten samples per row.
_EXAMPLE_A = [
    _N, _N, _N,
    [1, 1.1, 1.2, 1.3, 1.4, 1.5, 1.6, 1.7, 1.8, 1.9],
    [2, 1.9, 1.8, 1.7, 1.6, 1.5, 1.4, 1.3, 1.2, 1.1],
    _N,
    [1, 3, 5, 7, 9, 11, 9, 7, 5, 3],
    _N,
]
_EXAMPLE_B = [
    _N, _N,
    [0.998, 1, 1.1, 1.2, 1.3, 1.4, 1.5, 1.6, 1.7, 1.8],
    [1.9, 2, 1.9, 1.8, 1.7, 1.6, 1.5, 1.4, 1.3, 1.2],
    [1.1, 1.002, 0.998, 1.002, 0.998, 1.002, 0.998, 1.002, 0.998, 1.002],
    [0.998, 1, 3, 5, 7, 9, 11, 9, 7, 5],
    [3, 1.002, 0.998, 1.002, 0.998, 1.002, 0.998, 1.002, 0.998, 1.002],
    _N,
]

EXAMPLE_SD = np.array([0.0, 0.1, 0.25, 0.33, 0.395])
"""SD of both examples (state file 0, 0.1, 0.25, 0.33 plus the data end)."""


@pytest.fixture
def t80() -> np.ndarray:
    """80 samples at 0.005 s, parsed from three-decimal text as the trial files hold them."""
    return np.array([float(f"{k * 0.005:.3f}") for k in range(80)])


@pytest.fixture
def signal_a() -> np.ndarray:
    return np.array([v for row in _EXAMPLE_A for v in row], dtype=float)


@pytest.fixture
def signal_b() -> np.ndarray:
    return np.array([v for row in _EXAMPLE_B for v in row], dtype=float)


@pytest.fixture
def example_sd() -> np.ndarray:
    return EXAMPLE_SD.copy()
