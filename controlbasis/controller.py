"""Controllers: potential + sensor + effector + reference + gains -> a joint-velocity command.

`Controller.evaluate()` reads the model's last `update(q)` and returns a `ControlCommand`:
a velocity over the effector's joints (rad/s; times dt it is the per-cycle increment), the
Control Basis state, and what the composition and the QP need (task rows, update direction,
priority levels). It never raises on bad sensor data: a NaN/inf measurement gives state '-'
and a zero command.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Literal

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from controlbasis.effector import Effector
from controlbasis.potentials import Potential
from controlbasis.sensors import WORLD
from controlbasis.validation import as_vector

__all__ = ["State", "ControlCommand", "Controller"]


class State(StrEnum):
    """Control Basis controller state."""

    NO_REFERENCE = "X"  #: no reference set: the controller is off
    UNDEFINED = "-"  #: the potential is undefined (NaN/inf measurement)
    NOT_CONVERGED = "0"
    CONVERGED = "1"  #: phi <= tol_value and |d phi / dt| <= tol_rate


@dataclass
class ControlCommand:
    """One controller's (or compound's) output for one cycle.

    dq: effector joint velocities, rad/s (or m/s), never NaN.
    state: the controller state, or for a compound the member states concatenated in
        dominant-first order (e.g. "10").
    states: {member name: State}, dominant first.
    task_rows: stacked task Jacobians of all members (rows over effector joints), used by the
        `task` projection.
    update_rows: orthonormal rows spanning the members' (projected) updates, used by the
        `gradient` projection (rank-1 per member, as in the original code).
    levels: [(A, b)] priority levels for the QP, most important first: keep A dq = b.
    value / error / gradient: of the potential (primitive controllers only; None if undefined).
    """

    dq: np.ndarray
    state: str
    states: dict[str, State]
    task_rows: np.ndarray
    update_rows: np.ndarray
    levels: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    value: float | None = None
    error: np.ndarray | None = None
    gradient: np.ndarray | None = None


class Controller:
    """A primitive Control Basis controller phi|sigma tau: potential, sensor, effector.

    Parameters
    ----------
    potential: what is descended (e.g. `PosePotential()`, `ForcePotential()`).
    sensor: the matching sensor (`FrameSensor`, `WrenchSensor`, `JointPositionSensor`).
    effector: the commanded joint subset; the command has `effector.size` entries.
    reference: target in `reference_frame` coordinates (None: state 'X', zero command).
    gain: scalar or per-error-row gain, 1/s: dq = -gain * M(J) K e, M the mapping.
    mapping: "pinv" (damped pseudo-inverse J^T (J J^T + damping^2 I)^-1) or "transpose" (J^T).
    joints: per-joint mask, joint names (or booleans) of the effector this controller may
        move; Jacobian columns of the other joints are zeroed (their command is exactly 0).
    reference_frame: "world" or a model frame name in which `reference` is given; converted
        to world every cycle with that frame's current pose (the original wrote wrench
        references in the wrist sensor frame).
    tol_value, tol_rate: convergence thresholds on phi and |d phi / dt| (per second).
    name: unique name within a compound (defaults to potential@frame).

    Gains of the original (per 5 ms cycle) convert by dividing by dt: ForceGain 5e-5
    rad/(N*m) per cycle is gain=0.01 with K=1, mapping="transpose".
    """

    def __init__(
        self,
        potential: Potential,
        sensor: object,
        effector: Effector,
        reference: object = None,
        gain: ArrayLike = 1.0,
        *,
        mapping: Literal["pinv", "transpose"] = "pinv",
        joints: Sequence[str] | ArrayLike | None = None,
        reference_frame: str = WORLD,
        damping: float = 1e-3,
        tol_value: float = 1e-8,
        tol_rate: float = 1e-6,
        name: str | None = None,
    ):
        if mapping not in ("pinv", "transpose"):
            raise ValueError(f"mapping: must be 'pinv' or 'transpose', got {mapping!r}")
        if not damping >= 0:
            raise ValueError(f"damping: must be >= 0, got {damping}")
        if getattr(sensor, "model", effector.model) is not effector.model:
            raise ValueError("sensor: belongs to a different RobotModel than the effector")
        potential.bind(sensor, effector)
        self.potential = potential
        self.sensor = sensor
        self.effector = effector
        self.model = effector.model
        self.mapping = mapping
        self.damping = float(damping)
        self.gain = as_vector(gain, potential.dimension, "gain")
        self.mask = effector.mask(joints)
        self.reference_frame = reference_frame
        if reference_frame != WORLD:
            self._ref_frame_id = self.model.frame_id(reference_frame)
        self.tol_value, self.tol_rate = float(tol_value), float(tol_rate)
        frame = getattr(sensor, "frame", effector.name)
        self.name = name or f"{type(potential).__name__.removesuffix('Potential').lower()}@{frame}"
        self._reference = None
        self._previous_value: float | None = None
        self.reference = reference

    # ---------------------------------------------------------------- reference
    @property
    def reference(self) -> object:
        """The reference in `reference_frame` coordinates (None: controller off, state 'X')."""
        return self._reference

    @reference.setter
    def reference(self, value: object) -> None:
        if value is None and self.potential.needs_reference:
            self._reference = None
        else:
            self._reference = self.potential.check_reference(value)
        self._previous_value = None

    @property
    def active(self) -> bool:
        return self._reference is not None or not self.potential.needs_reference

    # ---------------------------------------------------------------- evaluation
    def evaluate(self, dt: float = 0.005) -> ControlCommand:
        """The command at the model's current kinematics; `dt` (s) only serves d phi / dt."""
        n = self.effector.size
        if not self.active:
            return self._idle(State.NO_REFERENCE)
        measurement = self.potential.measure(self.sensor)
        if not self.potential.is_finite(measurement):
            self._previous_value = None
            return self._idle(State.UNDEFINED)
        T_WA = None if self.reference_frame == WORLD else self.model.data.oMf[self._ref_frame_id]
        reference = self.potential.reference_in_world(self._reference, T_WA)
        pv = self.potential.evaluate(measurement, reference)
        J = self.potential.jacobian(self.sensor, measurement, reference)[:, self.effector.v_indices]
        if not self.mask.all():
            J = J * self.mask
        if not (np.isfinite(pv.value) and np.all(np.isfinite(J))):
            self._previous_value = None
            return self._idle(State.UNDEFINED)
        step = self.gain * pv.gradient
        if self.mapping == "transpose":
            dq = -(J.T @ step)
        else:
            JJt = J @ J.T
            JJt[np.diag_indices_from(JJt)] += self.damping**2
            dq = -(J.T @ np.linalg.solve(JJt, step))
        if not np.all(np.isfinite(dq)):
            dq = np.zeros(n)
        state = self._state(pv.value, dt)
        norm = float(np.linalg.norm(dq))
        update_rows = (dq / norm)[None, :] if norm > 1e-300 else np.zeros((0, n))
        return ControlCommand(
            dq=dq,
            state=state.value,
            states={self.name: state},
            task_rows=J,
            update_rows=update_rows,
            levels=[(J, J @ dq)],
            value=pv.value,
            error=pv.error,
            gradient=pv.gradient,
        )

    def _state(self, value: float, dt: float) -> State:
        prev, self._previous_value = self._previous_value, value
        if prev is None or value > self.tol_value:
            return State.NOT_CONVERGED
        rate = abs(value - prev) / dt if dt > 0 else 0.0
        return State.CONVERGED if rate <= self.tol_rate else State.NOT_CONVERGED

    def _idle(self, state: State) -> ControlCommand:
        n = self.effector.size
        return ControlCommand(
            dq=np.zeros(n),
            state=state.value,
            states={self.name: state},
            task_rows=np.zeros((0, n)),
            update_rows=np.zeros((0, n)),
            levels=[],
        )

    @property
    def members(self) -> list[Controller]:
        return [self]

    def __repr__(self) -> str:
        return f"Controller({self.name!r}, mapping={self.mapping!r})"


def pose_reference(position: ArrayLike, rotation: ArrayLike | None = None) -> pin.SE3:
    """A pose reference from a position (m) and a rotation matrix (default identity)."""
    R = np.eye(3) if rotation is None else np.asarray(rotation, dtype=float)
    return pin.SE3(R, as_vector(position, 3, "position"))
