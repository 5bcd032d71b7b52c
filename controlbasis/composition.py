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

__all__ = ["Compound", "subject_to", "nullspace_projector"]

Mode = Literal["gradient", "task"]


def nullspace_projector(rows: np.ndarray, rtol: float = 1e-10) -> np.ndarray:
    """I - A^+ A for A = `rows` (k, n); singular directions below rtol * s_max are kept."""
    n = rows.shape[1]
    if rows.shape[0] == 0:
        return np.eye(n)
    _, s, vt = np.linalg.svd(rows, full_matrices=False)
    if s.size == 0 or s[0] == 0.0:
        return np.eye(n)
    v = vt[s > rtol * s[0]]
    return np.eye(n) - v.T @ v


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
        self.subordinate, self.dominant, self.mode = subordinate, dominant, mode
        self.effector = dominant.effector
        self.model = self.effector.model
        self.name = f"({subordinate.name} < {dominant.name})"

    @property
    def members(self) -> list[Controller]:
        """Primitive controllers, dominant first."""
        return self.dominant.members + self.subordinate.members

    def evaluate(self, dt: float = 0.005) -> ControlCommand:
        dom = self.dominant.evaluate(dt)
        sub = self.subordinate.evaluate(dt)
        if self.mode == "task":
            N = nullspace_projector(dom.task_rows)
        else:
            U = dom.update_rows
            N = np.eye(self.effector.size) - U.T @ U
        projected = N @ sub.dq
        dq = dom.dq + projected
        if not np.all(np.isfinite(dq)):  # defensive: members never emit NaN
            dq = dom.dq.copy()
            projected = np.zeros_like(dq)
        norm = float(np.linalg.norm(projected))
        update_rows = dom.update_rows
        if norm > 1e-12 * max(1.0, float(np.linalg.norm(dom.dq))):
            # re-orthogonalise against the dominant basis (Gram-Schmidt, second pass)
            r = projected - update_rows.T @ (update_rows @ projected)
            rn = float(np.linalg.norm(r))
            if rn > 1e-300:
                update_rows = np.vstack([update_rows, r / rn])
        levels = dom.levels + [(A, A @ dq) for A, _ in sub.levels]
        states = {**dom.states, **sub.states}
        return ControlCommand(
            dq=dq,
            state="".join(s.value for s in states.values()),
            states=states,
            task_rows=np.vstack([dom.task_rows, sub.task_rows]),
            update_rows=update_rows,
            levels=levels,
        )

    def __repr__(self) -> str:
        return f"Compound({self.name}, mode={self.mode!r})"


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
