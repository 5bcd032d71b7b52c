"""HLB beliefs: joint probability of the key LLBs per automaton state (spec §7.4, paper §V-C).

``P_s(k) = prod over axes of f_axis(k)`` with f = bel(key) for a single key LLB, bel(AL) +
bel(FX) for ``AF``, 1 for no key (``NA``). Two key tables:

* ``code`` (``KeyLLBLookUp.m``): Rotation FX on Fz, My; Snap CT on Fx, My and AF elsewhere;
  Mating AF on every axis; the CT factor is the code's running maximum (f = bel(CT) only when it
  sets a new maximum, else 1).
* ``paper`` (Table II): Rotation FX on Fx, Fz, My; Snap CT on Fx, My and AF elsewhere; Mating FX
  on every axis; no running maximum.

The HLB belief curve (``probMethod = sum``, window ``L`` samples):
Rotation ``B = P_rot / 3``; Snap ``B = max(P_rot over its last L) / 3 + P_snp / 3``; Mating
``B = max(P_rot last L) / 3 + max(P_snp last L) / 3 + P_mat / 3``. Perfect beliefs give 1/3, 2/3, 1.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from rcbht.state_llbs import PROB_LLBS, STATES

KEY_TABLES: dict[str, dict[str, tuple[str | None, ...]]] = {
    "code": {
        "Rotation": (None, None, "FX", None, "FX", None),
        "Snap": ("CT", "AF", "AF", "AF", "CT", "AF"),
        "Mating": ("AF",) * 6,
    },
    "paper": {
        "Rotation": ("FX", None, "FX", None, "FX", None),
        "Snap": ("CT", "AF", "AF", "AF", "CT", "AF"),
        "Mating": ("FX",) * 6,
    },
}
"""Key LLB per state and axis (Fx, Fy, Fz, Mx, My, Mz); None = no key (``NA``)."""
HLB_METHODS = ("sum", "product")


@dataclass(frozen=True)
class Curve:
    """A per-sample belief with a validity mask (invalid samples come from degenerate filter
    updates; they are never NaN and are ignored by statistics)."""

    values: np.ndarray
    valid: np.ndarray

    @classmethod
    def empty(cls) -> Curve:
        return cls(np.zeros(0), np.zeros(0, bool))

    def __len__(self) -> int:
        return len(self.values)

    def window_max(self, length: int) -> float:
        """Max of the valid samples among the last ``length``; 0 when there are none."""
        v, ok = self.values[-length:], self.valid[-length:]
        return float(v[ok].max()) if ok.any() else 0.0


def key_factor(beliefs: np.ndarray, key: str | None) -> np.ndarray:
    """(K,) factor of one axis from its (K, 6) beliefs (no running max)."""
    if key is None:
        return np.ones(len(beliefs))
    if key == "AF":
        return beliefs[:, PROB_LLBS.index("AL")] + beliefs[:, PROB_LLBS.index("FX")]
    return beliefs[:, PROB_LLBS.index(key)]


def running_max_factor(bel: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """The code's CT factor: bel when it exceeds the running max so far (start 0), else 1.
    Invalid samples neither count nor change the maximum."""
    b = np.where(valid, bel, -np.inf)
    prev = np.concatenate([[0.0], np.maximum.accumulate(np.maximum(b, 0.0))[:-1]])
    return np.where(b > prev, bel, 1.0)


def key_product(beliefs: np.ndarray, valid: np.ndarray, keys: tuple[str | None, ...],
                ct_running_max: bool) -> Curve:
    """P_s(k) over one state: beliefs (K, 6 axes, 6 LLBs), valid (K, 6 axes)."""
    k = beliefs.shape[0]
    p = np.ones(k)
    ok = np.ones(k, dtype=bool)
    for axis, key in enumerate(keys):
        if key is None:
            continue
        if key == "CT" and ct_running_max:
            f = running_max_factor(beliefs[:, axis, PROB_LLBS.index("CT")], valid[:, axis])
        else:
            f = key_factor(beliefs[:, axis], key)
        p = p * f
        ok &= valid[:, axis]
    return Curve(p, ok)


def hlb_curves(key_products: Mapping[str, Curve], window: int, method: str = "sum"
               ) -> dict[str, Curve]:
    """Per state the HLB belief B(k) from the key products (spec §7.4)."""
    if method not in HLB_METHODS:
        raise ValueError(f"HLB method must be one of {HLB_METHODS}, got {method!r}")
    out: dict[str, Curve] = {}
    carried = 0.0 if method == "sum" else 1.0
    for s in STATES:
        p = key_products[s]
        if method == "sum":
            out[s] = Curve(carried + p.values / 3.0, p.valid)
            carried += p.window_max(window) / 3.0
        else:
            out[s] = Curve(carried * p.values, p.valid)
            carried *= p.window_max(window)
    return out
