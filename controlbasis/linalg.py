"""Small dense linear algebra used every control cycle (kept lean: matrices are ~6x7)."""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import lapack

__all__ = ["svd_thin", "row_basis", "all_finite", "identity"]

_IDENTITIES: dict[int, np.ndarray] = {}


def identity(n: int) -> np.ndarray:
    """A shared read-only n x n identity (lets the QP recognise identity task rows)."""
    eye = _IDENTITIES.get(n)
    if eye is None:
        eye = np.eye(n)
        eye.flags.writeable = False
        _IDENTITIES[n] = eye
    return eye


def svd_thin(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Thin SVD a = u diag(s) vt via LAPACK dgesdd (half the overhead of numpy's wrapper)."""
    u, s, vt, info = lapack.dgesdd(a, full_matrices=0)
    if info != 0:  # dgesdd did not converge: fall back to numpy's (gesdd with retries)
        return np.linalg.svd(a, full_matrices=False)
    return u, s, vt


def row_basis(rows: np.ndarray, rtol: float = 1e-10) -> np.ndarray:
    """Orthonormal basis (as rows) of the row space of `rows`; singular values below
    rtol * s_max count as zero."""
    if rows.shape[0] == 0 or rows.shape[1] == 0:
        return rows[:0]
    _, s, vt = svd_thin(rows)
    if s.size == 0 or not s[0] > 0.0:
        return rows[:0]
    return vt[s > rtol * s[0]]


def all_finite(a: np.ndarray) -> bool:
    """True when no entry is NaN or inf (a sum is NaN/inf exactly then, barring overflow)."""
    if a.ndim == 1:  # a Python sum over tolist() costs a third of ndarray.sum() at this size
        return math.isfinite(sum(a.tolist()))
    return math.isfinite(float(a.sum()))
