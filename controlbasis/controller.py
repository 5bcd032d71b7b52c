"""Controllers: potential + sensor + effector + reference + gains -> a joint-velocity command.

`Controller.evaluate()` reads the model's last `update(q)` and returns a `ControlCommand`:
a velocity over the effector's joints (rad/s; times dt it is the per-cycle increment), the
Control Basis state, and what the composition and the QP need (task rows, update direction,
priority levels). It never raises on bad sensor data: a NaN/inf measurement gives state '-'
and a zero command.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from enum import StrEnum
from typing import Literal

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike
from scipy.linalg import lapack

from controlbasis.effector import Effector
from controlbasis.linalg import identity, row_basis, svd_thin
from controlbasis.potentials import Potential
from controlbasis.sensors import WORLD
from controlbasis.validation import as_vector

__all__ = ["State", "ControlCommand", "Controller"]

# LAPACK by positional arguments (f2py parses keywords noticeably slower):
# dposv(a, b, lower, overwrite_a, overwrite_b), dpotrs(c, b, lower, overwrite_b)
_dposv, _dpotrs = lapack.dposv, lapack.dpotrs


class State(StrEnum):
    """Control Basis controller state."""

    NO_REFERENCE = "X"  #: no reference set: the controller is off
    UNDEFINED = "-"  #: the potential is undefined (NaN/inf measurement)
    NOT_CONVERGED = "0"
    CONVERGED = "1"  #: phi <= tol_value and |d phi / dt| <= tol_rate


# enum members as module constants: a plain global read costs less than the class attribute
_NOT_CONVERGED, _CONVERGED = State.NOT_CONVERGED, State.CONVERGED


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
    task_rows, update_rows and task_basis may be given as zero-argument callables: they are
    then computed on first access only (compounds need them only when nested).
    """

    __slots__ = ("dq", "state", "states", "levels", "value", "error", "gradient",
                 "_task_rows", "_update_rows", "_task_basis", "_gram")

    def __init__(
        self,
        dq: np.ndarray,
        state: str,
        states: dict[str, State],
        task_rows: np.ndarray | Callable[[], np.ndarray],
        update_rows: np.ndarray | Callable[[], np.ndarray],
        levels: list[tuple[np.ndarray, np.ndarray]] | None = None,
        value: float | None = None,
        error: np.ndarray | None = None,
        gradient: np.ndarray | None = None,
        task_basis: np.ndarray | Callable[[], np.ndarray] | None = None,
        gram: tuple[np.ndarray, np.ndarray] | None = None,
    ):
        self.dq, self.state, self.states = dq, state, states
        self.levels = [] if levels is None else levels
        self.value, self.error, self.gradient = value, error, gradient
        self._task_rows, self._update_rows = task_rows, update_rows
        self._task_basis = task_basis
        self._gram = gram  # (J, J J^T) of a primitive: projections by Cholesky, no SVD

    @property
    def task_rows(self) -> np.ndarray:
        if callable(self._task_rows):
            self._task_rows = self._task_rows()
        return self._task_rows

    @property
    def update_rows(self) -> np.ndarray:
        if callable(self._update_rows):
            self._update_rows = self._update_rows()
        return self._update_rows

    @property
    def task_basis(self) -> np.ndarray:
        """Orthonormal rows spanning the row space of `task_rows` (computed once, by SVD)."""
        if self._task_basis is None:
            self._task_basis = row_basis(self.task_rows)
        elif callable(self._task_basis):
            self._task_basis = self._task_basis()
        return self._task_basis

    def project_nullspace(self, v: np.ndarray) -> np.ndarray:
        """(I - A^+ A) v for A = `task_rows`: v without its components in the task row space."""
        if self._gram is not None:
            J, gram = self._gram
            if not isinstance(gram, tuple):  # first use: factorise J J^T (undamped)
                # factorise and solve in one LAPACK call (dposv, lower, in place); the Gram
                # matrix is symmetric, so its transpose is the Fortran-ordered array LAPACK
                # wants, and nothing reads it after this (only its factor L, kept below)
                L, y, info = _dposv(gram.T, J.dot(v), 1, 1, 1)
                d = L.diagonal().tolist()
                # well conditioned: Cholesky is exact to ~cond * eps; otherwise use the SVD
                ok = info == 0 and min(d) > 1e-3 * max(d)
                self._gram = (J, (L,)) if ok else None
                if ok:
                    return v - y.dot(J)
            else:
                y, _ = _dpotrs(gram[0], J.dot(v), 1, 1)
                return v - y.dot(J)
        B = self.task_basis
        return v - B.T.dot(B.dot(v)) if B.shape[0] else v

    def __repr__(self) -> str:
        return f"ControlCommand(state={self.state!r}, dq={np.array2string(self.dq, precision=4)})"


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
        self.gain = gain
        self.mask = effector.mask(joints)
        self.reference_frame = reference_frame
        self._ref_frame_id = (
            None if reference_frame == WORLD else self.model.frame_id(reference_frame)
        )
        self._masked = not self.mask.all()
        nv = self.model.nv
        all_cols = np.array_equal(effector.v_indices, np.arange(nv))
        self._columns = None if all_cols else effector.v_indices
        self._select = self._columns is not None or self._masked  # J needs column work
        self._damping2 = self.damping**2
        self._damping_eye: dict[int, np.ndarray] = {}
        # damping^2 I for this potential's error rows (J J^T is that size)
        self._damping_eye_m = self._damping_eye_for(potential.dimension)
        # joint-space potentials' Jacobian is the shared identity: J^T x is then x itself
        self._identity = identity(effector.size)
        self.tol_value, self.tol_rate = float(tol_value), float(tol_rate)
        frame = getattr(sensor, "frame", effector.name)
        self.name = name or f"{type(potential).__name__.removesuffix('Potential').lower()}@{frame}"
        self._reference = None
        self._previous_value: float | None = None
        self.reference = reference

    # ---------------------------------------------------------------- mapping
    @property
    def mapping(self) -> str:
        """"pinv" (damped pseudo-inverse) or "transpose" (J^T)."""
        return "transpose" if self._transpose else "pinv"

    @mapping.setter
    def mapping(self, value: str) -> None:
        if value not in ("pinv", "transpose"):
            raise ValueError(f"mapping: must be 'pinv' or 'transpose', got {value!r}")
        self._transpose = value == "transpose"

    # ---------------------------------------------------------------- gains
    @property
    def gain(self) -> np.ndarray:
        """Per-error-row gain, 1/s (a copy; assign to change it)."""
        return -self._neg_gain

    @gain.setter
    def gain(self, value: ArrayLike) -> None:
        self._neg_gain = -as_vector(value, self.potential.dimension, "gain")

    # ---------------------------------------------------------------- reference
    @property
    def reference(self) -> object:
        """The reference in `reference_frame` coordinates (None: controller off, state 'X');
        a copy: assign to change it."""
        return None if self._reference is None else self._reference.copy()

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
        potential = self.potential
        reference = self._reference
        if reference is None and potential.needs_reference:  # not self.active
            return self._idle(State.NO_REFERENCE)
        if self._ref_frame_id is not None:
            if not self.model.q_finite:  # the reference frame's pose is undefined
                self._previous_value = None
                return self._idle(State.UNDEFINED)
            T_WA = self.model.data.oMf[self._ref_frame_id]
            reference = potential.reference_in_world(reference, T_WA)
        terms = potential.evaluate_sensor(self.sensor, reference)
        if terms is None:  # NaN/inf measurement
            self._previous_value = None
            return self._idle(State.UNDEFINED)
        value, error, gradient, J = terms
        if self._select:
            if self._columns is not None:
                J = J[:, self._columns]
            if self._masked:
                J = J * self.mask
        if not math.isfinite(value):  # J is finite whenever q is (checked by the sensor)
            self._previous_value = None
            return self._idle(State.UNDEFINED)
        neg_step = self._neg_gain * gradient  # -gain * K e: dq = M(J) neg_step
        gram = None
        if self._transpose:
            # v.dot(J) is J^T v without the transposed view's slower BLAS path
            dq = neg_step if J is self._identity else neg_step.dot(J)
        elif self._damping2 > 0:
            # damped pseudo-inverse by Cholesky (see `_damped_pinv_step`), inlined: this runs
            # for every pose controller every cycle
            JJt = J.dot(J.T.copy())  # a C-ordered J^T: the plain product, same sums and order
            # lower, overwriting both operands (temporaries of this call)
            _, y, info = _dposv((JJt + self._damping_eye_m).T, neg_step, 1, 1, 1)
            if info == 0:
                dq, gram = y.dot(J), (J, JJt)
            else:
                dq, gram = self._damped_pinv_step(J, neg_step, negated=True)
        else:
            dq, gram = self._damped_pinv_step(J, neg_step, negated=True)
        if not math.isfinite(sum(dq.tolist())):  # all_finite, inlined
            dq = np.zeros(self.effector.size)
        # the state (`_state`, inlined): converged by phi and its rate
        prev, self._previous_value = self._previous_value, value
        if prev is None or value > self.tol_value:
            state = _NOT_CONVERGED
        else:
            rate = abs(value - prev) / dt if dt > 0 else 0.0
            state = _CONVERGED if rate <= self.tol_rate else _NOT_CONVERGED
        return ControlCommand(
            dq,
            state,
            {self.name: state},
            J,
            lambda: _unit_row(dq),
            # joint-space rows keep dq itself (nothing downstream writes into level targets)
            [(J, dq if J is self._identity else J.dot(dq))],
            value,
            error,
            gradient,
            None,
            gram,
        )

    def _damping_eye_for(self, m: int) -> np.ndarray:
        damp = self._damping_eye.get(m)
        if damp is None:
            damp = self._damping_eye[m] = self._damping2 * np.eye(m)
        return damp

    def _damped_pinv_step(self, J: np.ndarray, step: np.ndarray, negated: bool = False):
        """-J^T (J J^T + damping^2 I)^-1 step by Cholesky; SVD when that fails (rank loss).
        With `negated`, `step` is already -step (and the result is J^+ step)."""
        sign = 1.0 if negated else -1.0
        JJt = J.dot(J.T)
        m = JJt.shape[0]
        if self._damping2 > 0:
            damp = self._damping_eye_for(m)
            # factorise and solve in one LAPACK call; symmetric, so .T is the Fortran layout
            _, y, info = lapack.dposv((JJt + damp).T, step, lower=1, overwrite_a=1)
            if info == 0:
                if not negated:
                    y *= -1.0
                return y.dot(J), (J, JJt)
        u, s, vt = svd_thin(J)
        s0 = s[0] if s.size else 0.0
        inv = np.where(s > 1e-12 * s0, s / (s * s + self._damping2 + (s == 0)), 0.0)
        return sign * vt.T.dot(inv * u.T.dot(step)), (J, JJt)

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
            state=state,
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


def _unit_row(dq: np.ndarray) -> np.ndarray:
    """dq / |dq| as a 1-row matrix (no rows if dq is 0): the gradient-mode update basis."""
    norm = math.sqrt(float(dq.dot(dq)))
    return (dq / norm)[None, :] if norm > 1e-300 else np.zeros((0, dq.size))


def pose_reference(position: ArrayLike, rotation: ArrayLike | None = None) -> pin.SE3:
    """A pose reference from a position (m) and a rotation matrix (default identity)."""
    R = np.eye(3) if rotation is None else np.asarray(rotation, dtype=float)
    return pin.SE3(R, as_vector(position, 3, "position"))
