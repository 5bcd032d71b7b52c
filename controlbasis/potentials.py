"""Potentials: phi = 1/2 e^T K e over a sensor's measurement, each with value, error, gradient.

A potential is data (its stiffness K, diagonal) plus three computations:
- `measure(sensor)`: the current value in world coordinates (e.g. a force in world axes);
- `evaluate(measurement, reference)`: a `PotentialValue` (value, error e, gradient K e, where
  the gradient is d phi / d e in the error's coordinates);
- `jacobian(sensor, measurement, reference)`: d e / d v, shape (dimension, nv), which the
  controller maps back to joint space (transpose or damped pseudo-inverse).
References are converted to world coordinates by `reference_in_world(reference, T_WA)` from
the frame A they were given in (see `Controller.reference_frame`).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from controlbasis.effector import Effector
from controlbasis.linalg import all_finite, identity
from controlbasis.sensors import FrameSensor, JointPositionSensor, WrenchSensor
from controlbasis.validation import as_finite_vector, as_rotation, as_vector, is_rotation

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

__all__ = [
    "PotentialValue",
    "Potential",
    "PositionPotential",
    "OrientationPotential",
    "PosePotential",
    "ForcePotential",
    "MomentPotential",
    "PosturePotential",
    "JointLimitBarrier",
]


class PotentialValue(NamedTuple):
    """phi (value), the error e it is built on, and d phi / d e = K e (gradient)."""

    value: float
    error: np.ndarray
    gradient: np.ndarray


class Potential(ABC):
    """Quadratic spring phi = 1/2 e^T K e; K is diagonal (`stiffness`, one entry per error row)."""

    dimension: int = 0
    sensor_type: type = object
    #: False for potentials whose reference is built in (the joint-limit barrier)
    needs_reference: bool = True

    def __init__(self, stiffness: ArrayLike = 1.0):
        self.stiffness = stiffness

    @property
    def stiffness(self) -> np.ndarray:
        """Diagonal of K, one entry per error row."""
        return self._stiffness

    @stiffness.setter
    def stiffness(self, value: ArrayLike) -> None:
        k = as_vector(value, self.dimension, f"{type(self).__name__}.stiffness")
        if np.any(~np.isfinite(k)) or np.any(k < 0):
            raise ValueError(f"{type(self).__name__}.stiffness: must be finite and >= 0")
        self._stiffness = k
        # K = I (the usual case): the gradient is the error itself, one product fewer per cycle
        self._unit_stiffness = bool(np.all(k == 1.0))

    def _gradient(self, e: np.ndarray) -> np.ndarray:
        """K e; e itself when K = I (error and gradient are then one array: read, never write)."""
        return e if self._unit_stiffness else self._stiffness * e

    def bind(self, sensor: object, effector: Effector) -> None:
        """Check the sensor type (and learn sizes); called once by the controller."""
        if not isinstance(sensor, self.sensor_type):
            raise ValueError(
                f"sensor: {type(self).__name__} needs a {self.sensor_type.__name__}, "
                f"got {type(sensor).__name__}"
            )

    @abstractmethod
    def check_reference(self, reference: object) -> object:
        """Validated copy of a reference (ValueError naming `reference` on a wrong size)."""

    def reference_in_world(self, reference: object, T_WA: pin.SE3 | None) -> object:
        """The reference converted from frame A to world (T_WA None: already in world)."""
        return reference

    @abstractmethod
    def measure(self, sensor: object) -> object:
        """Current measurement in world coordinates."""

    @abstractmethod
    def error(self, measurement: object, reference: object) -> np.ndarray:
        """e = measurement - reference (on SO(3): the log of the relative rotation)."""

    @abstractmethod
    def jacobian(self, sensor: object, measurement: object, reference: object) -> np.ndarray:
        """d e / d v, shape (dimension, nv)."""

    def evaluate(self, measurement: object, reference: object) -> PotentialValue:
        e = self.error(measurement, reference)
        g = self._gradient(e)
        return PotentialValue(0.5 * float(e.dot(g)), e, g)

    def evaluate_with_jacobian(
        self, sensor: object, measurement: object, reference: object
    ) -> tuple[PotentialValue, np.ndarray]:
        """`evaluate` and `jacobian` together (potentials override it to share work)."""
        return self.evaluate(measurement, reference), self.jacobian(sensor, measurement, reference)

    def is_finite(self, sensor: object, measurement: object) -> bool:
        """Whether the measurement is defined; kinematic values are iff q was finite."""
        return sensor.model.q_finite

    def evaluate_sensor(
        self, sensor: object, reference: object
    ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray] | None:
        """(value, error, gradient, jacobian) at the sensor's current reading (`reference` in
        world), or None when the reading is undefined (NaN/inf): what a controller needs every
        cycle, in one call. Built from `measure`, `is_finite` and `evaluate_with_jacobian`;
        potentials override it to skip the intermediate objects."""
        measurement = self.measure(sensor)
        if not self.is_finite(sensor, measurement):
            return None
        pv, J = self.evaluate_with_jacobian(sensor, measurement, reference)
        return pv.value, pv.error, pv.gradient, J


# ------------------------------------------------------------------------ Cartesian
class PositionPotential(Potential):
    """Position of a frame's origin: e = p_W - p_ref_W (m, world axes). K in N/m-like units."""

    dimension = 3
    sensor_type = FrameSensor

    def check_reference(self, reference):
        return as_finite_vector(reference, 3, "reference (position, m)")

    def reference_in_world(self, reference, T_WA):
        return reference if T_WA is None else T_WA.act(reference)

    def measure(self, sensor: FrameSensor):
        return sensor.model.data.oMf[sensor.frame_index].translation.copy()

    def error(self, measurement, reference):
        return measurement - reference

    def jacobian(self, sensor: FrameSensor, measurement, reference):
        return sensor.jacobian()[:3]


class OrientationPotential(Potential):
    """Attitude of a frame: e = log3(R_ref^T R) (rad, the frame's own axes), exact via Jlog3."""

    dimension = 3
    sensor_type = FrameSensor

    def check_reference(self, reference):
        return as_rotation(reference, "reference (rotation matrix)")

    def reference_in_world(self, reference, T_WA):
        return reference if T_WA is None else T_WA.rotation @ reference

    def measure(self, sensor: FrameSensor):
        return sensor.model.data.oMf[sensor.frame_index].rotation.copy()

    def error(self, measurement, reference):
        return pin.log3(reference.T @ measurement)

    def jacobian(self, sensor: FrameSensor, measurement, reference):
        J = sensor.jacobian()
        return pin.Jlog3(reference.T @ measurement) @ measurement.T @ J[3:]


class PosePotential(Potential):
    """Pose of a frame: e = [p_W - p_ref_W ; log3(R_ref^T R)] (m; rad in the frame's axes).

    The reference is a `pinocchio.SE3` or a 4x4 homogeneous matrix. Stiffness has 6 entries
    (3 position, 3 orientation) or one scalar.
    """

    dimension = 6
    sensor_type = FrameSensor

    def __init__(self, stiffness: ArrayLike = 1.0):
        super().__init__(stiffness)
        self._jacobian_map = np.eye(6)  # lower-right block rewritten every evaluation
        # the last checked reference and its parts (R_ref^T, p_ref): evaluating against it
        # then reads no SE3 attribute (each read builds a new array object in Pinocchio)
        self._checked: tuple[pin.SE3, np.ndarray, np.ndarray] | None = None

    def check_reference(self, reference):
        if isinstance(reference, pin.SE3):
            T = reference.copy()
            R, p = T.rotation, T.translation  # always 3x3 and 3 floats in an SE3
            if not is_rotation(R.tolist(), 1e-6):
                as_rotation(R, "reference (pose rotation)", copy=False)  # raises the error
            if not math.isfinite(sum(p.tolist())):
                raise ValueError(
                    f"reference (pose translation, m): values must be finite, got {p}"
                )
            self._checked = (T, R.T, p)
            return T
        H = np.asarray(reference, dtype=float)
        if H.shape != (4, 4):
            raise ValueError(f"reference (pose): expected SE3 or 4x4, got shape {H.shape}")
        R, p = H[:3, :3].copy(), H[:3, 3].copy()
        as_rotation(R, "reference (pose rotation)", copy=False)
        if not all_finite(p):
            raise ValueError(f"reference (pose translation, m): values must be finite, got {p}")
        T = pin.SE3(R, p)
        self._checked = (T, R.T, p)
        return T

    def reference_in_world(self, reference, T_WA):
        return reference if T_WA is None else T_WA * reference

    def measure(self, sensor: FrameSensor):
        return sensor.model._oMf[sensor.frame_index]  # read-only view, valid this cycle

    def error(self, measurement, reference):
        e = np.empty(6)
        e[:3] = measurement.translation - reference.translation
        e[3:] = pin.log3(reference.rotation.T @ measurement.rotation)
        return e

    def jacobian(self, sensor: FrameSensor, measurement, reference):
        return self.evaluate_with_jacobian(sensor, measurement, reference)[1]

    def evaluate_with_jacobian(self, sensor, measurement, reference):
        value, e, g, J = self._terms(sensor, measurement, reference)
        return PotentialValue(value, e, g), J

    def evaluate_sensor(self, sensor, reference):
        model = sensor.model
        if not model.q_finite:
            return None
        return self._terms(sensor, model._oMf[sensor.frame_index], reference)

    def _terms(self, sensor, measurement, reference):
        # ndarray.dot, not @: for these 3x3..6x7 operands matmul's dispatch costs several
        # times the arithmetic, and this runs every control cycle
        checked = self._checked
        if checked is not None and checked[0] is reference:  # held, so `is` cannot alias
            R_ref_T, p_ref = checked[1], checked[2]
        else:  # e.g. a reference converted from another frame this cycle
            R_ref_T, p_ref = reference.rotation.T, reference.translation
        R = measurement.rotation
        R_err = R_ref_T.dot(R)  # R_ref^T R (.T is a free view)
        e = np.concatenate((measurement.translation - p_ref, pin.log3(R_err)))
        g = e if self._unit_stiffness else self._stiffness * e
        # J = blockdiag(I, Jlog3(R_err) R^T) J_LWA: one 6x6 product, its identity block fixed
        M = self._jacobian_map
        M[3:, 3:] = pin.Jlog3(R_err).dot(R.T)
        model = sensor.model
        J = M.dot(pin.getFrameJacobian(model.model, model.data, sensor.frame_index, _LWA))
        return 0.5 * float(e.dot(g)), e, g, J


# ------------------------------------------------------------------------ wrench
class _WrenchPart(Potential):
    dimension = 3
    sensor_type = WrenchSensor
    _rows = slice(0, 3)
    _unit = "N"

    def check_reference(self, reference):
        return as_finite_vector(reference, 3, f"reference ({self._unit})")

    def reference_in_world(self, reference, T_WA):
        return reference if T_WA is None else T_WA.rotation @ reference

    def measure(self, sensor: WrenchSensor):
        return sensor.wrench_world()[self._rows]

    def is_finite(self, sensor, measurement) -> bool:
        return sensor.model.q_finite and bool(np.isfinite(measurement).all())

    def error(self, measurement, reference):
        return measurement - reference

    def jacobian(self, sensor: WrenchSensor, measurement, reference):
        # Against a stiff contact the sensed reaction changes as -K_c J v: K_c is unknown and
        # absorbed in the gain, leaving -J (+J if the source reports the robot's own push).
        J = sensor.jacobian()[self._rows]
        return -J if sensor.reaction else J.copy()


class ForcePotential(_WrenchPart):
    """Force at the wrench sensor: e = f_W - f_ref_W (N, world axes).

    Mapped by J^T this is the original's Delta q = K_F J^T (f - f_ref).
    """


class MomentPotential(_WrenchPart):
    """Moment at the wrench sensor origin: e = m_W - m_ref_W (N*m, world axes)."""

    _rows = slice(3, 6)
    _unit = "N*m"


# ------------------------------------------------------------------------ joint space
class _JointSpace(Potential):
    sensor_type = JointPositionSensor

    def __init__(self, stiffness: ArrayLike = 1.0):
        self._stiffness_arg = stiffness
        self.stiffness = np.zeros(0)

    def bind(self, sensor, effector):
        super().bind(sensor, effector)
        if sensor.effector is not effector:
            raise ValueError("sensor: a joint-space potential needs the controller's own effector")
        self.dimension = effector.size
        self.effector = effector
        Potential.__init__(self, self._stiffness_arg)
        nv = effector.model.nv
        if np.array_equal(effector.v_indices, np.arange(nv)):
            self._selection = identity(nv)
        else:
            self._selection = np.zeros((effector.size, nv))
            self._selection[np.arange(effector.size), effector.v_indices] = 1.0

    def measure(self, sensor: JointPositionSensor):
        # a view of the model's q (never written in place: `update` replaces it), which the
        # errors below only read; a contiguous effector needs no gather
        eff = self.effector
        if eff._q_full:
            return sensor.model.q
        sl = eff._q_slice
        return sensor.model.q[sl] if sl is not None else sensor.positions()

    def jacobian(self, sensor, measurement, reference):
        return self._selection


class PosturePotential(_JointSpace):
    """Joint posture: e = q - q_ref over the effector's joints (rad or m)."""

    def check_reference(self, reference):
        return as_finite_vector(reference, self.dimension, "reference (posture, effector joints)")

    def error(self, measurement, reference):
        return measurement - reference

    def evaluate_with_jacobian(self, sensor, measurement, reference):
        e = measurement - reference
        g = e if self._unit_stiffness else self._stiffness * e
        return PotentialValue(0.5 * float(e.dot(g)), e, g), self._selection

    def evaluate_sensor(self, sensor, reference):
        model = sensor.model
        if not model.q_finite:
            return None
        e = (model.q if self.effector._q_full else self.measure(sensor)) - reference
        g = e if self._unit_stiffness else self._stiffness * e
        return 0.5 * float(e.dot(g)), e, g, self._selection


class JointLimitBarrier(_JointSpace):
    """Soft barrier keeping joints `margin` away from their limits (rad or m).

    e_i = max(0, q_i - (hi_i - margin)) - max(0, (lo_i + margin) - q_i): zero in the safe
    interior, growing linearly into the margin band, so phi is C^1 and its descent pushes the
    joint back inside. Needs no reference (the effector's limits are the reference).
    """

    needs_reference = False

    def __init__(self, stiffness: ArrayLike = 1.0, margin: float = 0.1):
        super().__init__(stiffness)
        if not margin >= 0:
            raise ValueError(f"margin: must be >= 0, got {margin}")
        self.margin = float(margin)

    def check_reference(self, reference):
        return None

    def error(self, measurement, reference):
        lo = self.effector.position_lower + self.margin
        hi = self.effector.position_upper - self.margin
        return np.maximum(0.0, measurement - hi) - np.maximum(0.0, lo - measurement)
