"""Effectors: the named joint subset a controller commands, with its limits."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from controlbasis.errors import UnknownNameError
from controlbasis.model import RobotModel
from controlbasis.validation import as_vector

__all__ = ["Effector"]


class Effector:
    """A named subset of 1-DoF joints of `model`; every other joint is held where it is.

    Commands of controllers using this effector are vectors over `joint_names`, in that order
    (rad/s or m/s). Limits default to the URDF's; `position_lower`, `position_upper` and
    `velocity_limit` (over the same joints) replace them; a `QPResolver` reads them once, when
    it is built. E.g. HIRO's right arm:
    ``Effector(model, [f"RARM_JOINT{i}" for i in range(6)])``.
    """

    def __init__(
        self,
        model: RobotModel,
        joint_names: Sequence[str] | None = None,
        *,
        position_lower: ArrayLike | None = None,
        position_upper: ArrayLike | None = None,
        velocity_limit: ArrayLike | None = None,
        name: str = "effector",
    ):
        self.model = model
        self.name = name
        names = tuple(model.joint_names if joint_names is None else joint_names)
        if len(names) == 0:
            raise ValueError("joint_names: an effector needs at least one joint")
        if len(set(names)) != len(names):
            raise ValueError(f"joint_names: duplicates in {names}")
        self.joint_names = names
        self.v_indices = np.array([model.joint_v_index(n) for n in names], dtype=int)
        q_idx = [model.joint_q_index(n) for n in names]
        self._q_has_position = np.array([i is not None for i in q_idx])
        self.q_indices = np.array([-1 if i is None else i for i in q_idx], dtype=int)
        self._all_positions = bool(self._q_has_position.all())
        self._additive = self._all_positions and model.nq == model.nv
        # contiguous joints (the usual case) are read and advanced through a slice, which
        # costs a fraction of fancy indexing on every control cycle
        self._q_slice = _as_slice(self.q_indices) if self._all_positions else None
        # the effector is all of q, in order (a fixed arm): q itself, no slicing at all
        self._q_full = self._additive and self._q_slice == slice(0, model.nq)
        self.size = len(names)

        lo = np.full(self.size, -np.inf)
        hi = np.full(self.size, np.inf)
        m = self._q_has_position
        lo[m] = model.position_lower[self.q_indices[m]]
        hi[m] = model.position_upper[self.q_indices[m]]
        vmax = model.velocity_limit[self.v_indices]
        if position_lower is not None:
            lo = as_vector(position_lower, self.size, "position_lower")
        if position_upper is not None:
            hi = as_vector(position_upper, self.size, "position_upper")
        if velocity_limit is not None:
            vmax = as_vector(velocity_limit, self.size, "velocity_limit")
        if np.any(lo > hi):
            raise ValueError("position_lower/position_upper: lower limit above upper limit")
        if np.any(~(vmax > 0)):
            raise ValueError("velocity_limit: must be > 0 (use inf for unlimited)")
        self.position_lower, self.position_upper, self.velocity_limit = lo, hi, vmax

    def index(self, joint: str) -> int:
        """Position of `joint` in this effector's command vectors."""
        try:
            return self.joint_names.index(joint)
        except ValueError:
            kind = f"joint of effector {self.name!r}"
            raise UnknownNameError(kind, joint, self.joint_names) from None

    def mask(self, joints: Sequence[str] | ArrayLike | None) -> np.ndarray:
        """Boolean mask over this effector's joints from joint names or booleans (None: all)."""
        if joints is None:
            return np.ones(self.size, dtype=bool)
        items = list(joints)
        if items and all(isinstance(j, str) for j in items):
            out = np.zeros(self.size, dtype=bool)
            out[[self.index(j) for j in items]] = True
            return out
        arr = np.asarray(items)
        if arr.shape != (self.size,):
            raise ValueError(f"joints: expected {self.size} booleans or names, got {arr.shape}")
        return arr.astype(bool)

    def positions(self, q: ArrayLike | None = None) -> np.ndarray:
        """This effector's joint positions in `q` (default: the model's last update)."""
        q = self.model.q if q is None else np.asarray(q, dtype=float)
        if self._q_slice is not None:
            return q[self._q_slice].copy()
        if self._all_positions:
            return q[self.q_indices]
        out = np.zeros(self.size)
        m = self._q_has_position
        out[m] = q[self.q_indices[m]]
        return out

    def columns(self, jacobian: np.ndarray) -> np.ndarray:
        """The columns of a (rows, nv) Jacobian belonging to this effector: (rows, size)."""
        return jacobian[:, self.v_indices]

    def apply(self, q: ArrayLike, dq: ArrayLike, dt: float) -> np.ndarray:
        """q advanced by the effector velocity `dq` for `dt` s; other joints unchanged."""
        if self._additive:
            return self._advance(np.array(q, dtype=float), np.asarray(dq) * dt)
        v = np.zeros(self.model.nv)
        v[self.v_indices] = dq
        return self.model.integrate(q, v, dt)

    def _advance(self, q_next: np.ndarray, delta_q: np.ndarray) -> np.ndarray:
        """q_next (a fresh copy of q, additive effectors only) += delta_q on these joints."""
        if self._q_slice is not None:
            q_next[self._q_slice] += delta_q
        else:
            q_next[self.q_indices] += delta_q
        return q_next

    def __repr__(self) -> str:
        return f"Effector({self.name!r}, {list(self.joint_names)})"


def _as_slice(indices: np.ndarray) -> slice | None:
    """slice(a, b) when `indices` is a, a+1, ..., b-1; else None."""
    if indices.size and np.array_equal(indices, np.arange(indices[0], indices[0] + indices.size)):
        return slice(int(indices[0]), int(indices[0]) + indices.size)
    return None
