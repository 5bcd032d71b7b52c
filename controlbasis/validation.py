"""Input checks shared by the library: one-line ValueErrors that name the offending field."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike


def as_vector(value: ArrayLike, size: int, field: str) -> np.ndarray:
    """`value` as a float vector of length `size` (a scalar is broadcast), else ValueError."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return np.full(size, float(arr))
    arr = arr.reshape(-1) if arr.ndim == 2 and 1 in arr.shape else arr
    if arr.shape != (size,):
        raise ValueError(f"{field}: expected {size} values, got shape {np.shape(value)}")
    return arr.astype(float, copy=True)


def as_finite_vector(value: ArrayLike, size: int, field: str) -> np.ndarray:
    """Like `as_vector`, and every entry must be finite."""
    arr = as_vector(value, size, field)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{field}: values must be finite, got {arr}")
    return arr


def as_rotation(value: ArrayLike, field: str, copy: bool = True) -> np.ndarray:
    """A 3x3 rotation matrix (orthonormal, det +1 within 1e-6), else ValueError."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3, 3):
        raise ValueError(f"{field}: expected a 3x3 rotation matrix, got shape {arr.shape}")
    # one test covers NaN/inf too: a comparison with NaN is False
    if not is_rotation(arr.tolist(), 1e-6):
        if not math.isfinite(float(arr.sum())):
            raise ValueError(f"{field}: rotation must be finite")
        raise ValueError(f"{field}: matrix is not a rotation (R^T R != I or det < 0)")
    return arr.copy() if copy else arr


def is_rotation(m: list[list[float]], tol: float) -> bool:
    """Whether m is a rotation matrix within `tol` entrywise: its first two columns are unit
    and orthogonal, and the third is their cross product (so R^T R = I and det R = +1). In
    plain Python: for a 3x3 that is cheaper than numpy's per-call overhead, and every pose
    reference set goes through here. NaN fails every comparison."""
    (a, b, c), (d, e, f), (g, h, i) = m
    return (
        abs(a * a + d * d + g * g - 1.0) <= tol
        and abs(b * b + e * e + h * h - 1.0) <= tol
        and abs(a * b + d * e + g * h) <= tol
        and abs(d * h - g * e - c) <= tol
        and abs(g * b - a * h - f) <= tol
        and abs(a * e - d * b - i) <= tol
    )
