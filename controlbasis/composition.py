"""Dominant/subordinate composition: `subject_to(subordinate, dominant)`, the paper's ◁.

dq = dq_dom + N dq_sub, with N chosen by `mode`:
- "gradient": N = I - U^T U, U an orthonormal basis of the dominant's joint-space update(s)
  (rank 1 for a primitive dominant: the Control Basis' and the original code's projector
  I - u u^T / u^T u built from the dominant's update vector u).
- "task": N = I - A^+ A, A the stacked task Jacobians of all dominant members (classic task
  priority: the subordinate cannot change the dominant's task velocity).
Compounds nest: a compound can be the dominant or the subordinate of another compound.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from controlbasis.controller import ControlCommand, Controller
from controlbasis.linalg import identity, row_basis

__all__ = ["Compound", "subject_to", "nullspace_projector"]

Mode = Literal["gradient", "task"]


def nullspace_projector(rows: np.ndarray, rtol: float = 1e-10) -> np.ndarray:
    """I - A^+ A for A = `rows` (k, n); singular directions below rtol * s_max are kept."""
    v = row_basis(rows, rtol)
    return np.eye(rows.shape[1]) - v.T @ v


class Compound:
    """`subordinate` subject to `dominant` (see module docstring); build with `subject_to`."""

    def __init__(
        self, subordinate: Controller | Compound, dominant: Controller | Compound, mode: Mode
    ):
        if mode not in ("gradient", "task"):
            raise ValueError(f"mode: must be 'gradient' or 'task', got {mode!r}")
        if subordinate.effector is not dominant.effector:
            raise ValueError(
                "subordinate/dominant: must command the same Effector "
                f"({subordinate.effector.name!r} vs {dominant.effector.name!r}); use joint masks"
            )
        names = [m.name for m in dominant.members] + [m.name for m in subordinate.members]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(
                f"name: controller names must be unique in a compound, repeated {sorted(dup)}"
            )
        self.subordinate, self.dominant = subordinate, dominant
        self._mode: Mode = mode
        self._task = mode == "task"
        self.effector = dominant.effector
        self.model = self.effector.model
        self.name = f"({subordinate.name} < {dominant.name})"
        self._identity = identity(self.effector.size)  # joint-space rows: A dq is dq

    @property
    def mode(self) -> Mode:
        """The projection mode, "gradient" or "task" (fixed: build a new compound to change it)."""
        return self._mode

    @property
    def members(self) -> list[Controller]:
        """Primitive controllers, dominant first."""
        return self.dominant.members + self.subordinate.members

    def evaluate(self, dt: float = 0.005) -> ControlCommand:
        dom = self.dominant.evaluate(dt)
        sub = self.subordinate.evaluate(dt)
        if self._task:
            projected = dom.project_nullspace(sub.dq)
        else:  # N = I - U^T U with U orthonormal rows, applied without forming N
            U = dom.update_rows
            projected = sub.dq - U.T.dot(U.dot(sub.dq)) if U.shape[0] else sub.dq
        dq = dom.dq + projected  # finite: members never emit NaN
        eye = self._identity
        # joint-space rows keep dq itself (nothing downstream writes into level targets)
        levels = dom.levels.copy()
        for A, _ in sub.levels:
            levels.append((A, dq if A is eye else A.dot(dq)))
        states = {**dom.states, **sub.states}
        return ControlCommand(
            dq,
            "".join(states.values()),
            states,
            lambda: np.vstack([dom.task_rows, sub.task_rows]),
            lambda: _extend_basis(dom.update_rows, projected, dom.dq),
            levels,
        )

    def __repr__(self) -> str:
        return f"Compound({self.name}, mode={self.mode!r})"


def _extend_basis(U: np.ndarray, projected: np.ndarray, dq_dom: np.ndarray) -> np.ndarray:
    """U with the normalised projected subordinate update appended (if not negligible)."""
    norm = float(np.sqrt(projected.dot(projected)))
    if norm <= 1e-12 * max(1.0, float(np.sqrt(dq_dom.dot(dq_dom)))):
        return U
    r = projected - U.T.dot(U.dot(projected)) if U.shape[0] else projected  # Gram-Schmidt pass 2
    rn = float(np.sqrt(r.dot(r)))
    return np.vstack([U, r / rn]) if rn > 1e-300 else U


def subject_to(
    subordinate: Controller | Compound, dominant: Controller | Compound, mode: Mode = "gradient"
) -> Compound:
    """The compound `subordinate ◁ dominant` (subordinate subject to dominant).

    mode="gradient": project the subordinate orthogonally to the dominant's update (the
    Control Basis / original Pivot Approach); mode="task": onto the nullspace of the dominant's
    task Jacobians (classic task priority). Nest for n levels:
    ``subject_to(posture, subject_to(orientation, position, "task"), "task")``.
    """
    return Compound(subordinate, dominant, mode)
