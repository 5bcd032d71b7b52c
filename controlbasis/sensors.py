"""Sensors: what a controller measures, each naming the frame its values are expressed in.

All sensors read the kinematics of the model's last `RobotModel.update(q)`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from controlbasis.effector import Effector
from controlbasis.model import Convention, RobotModel

__all__ = ["FrameSensor", "JointPositionSensor", "WrenchSensor", "WORLD"]

WORLD = "world"
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class FrameSensor:
    """Pose of a named frame: position (m), rotation, and its frame Jacobian.

    `relative_to` is "world" (default) or any frame name of the model; the value is then
    expressed in that frame (T_AF = T_WA^-1 T_WF).
    """

    def __init__(self, model: RobotModel, frame: str):
        self.model = model
        self.frame = frame
        self.frame_index = model.frame_id(frame)
        self.name = f"frame:{frame}"

    def pose(self, relative_to: str = WORLD) -> pin.SE3:
        T = self.model.data.oMf[self.frame_index]
        if relative_to == WORLD:
            return pin.SE3(T)
        return self.model.data.oMf[self.model.frame_id(relative_to)].actInv(T)

    def position(self, relative_to: str = WORLD) -> np.ndarray:
        """Frame origin, m, shape (3,), in `relative_to`."""
        return self.pose(relative_to).translation.copy()

    def rotation(self, relative_to: str = WORLD) -> np.ndarray:
        """Frame attitude R_AF, (3, 3), in `relative_to`."""
        return self.pose(relative_to).rotation.copy()

    def jacobian(self, convention: Convention | str = Convention.LOCAL_WORLD_ALIGNED) -> np.ndarray:
        """(6, nv) frame Jacobian, linear rows first."""
        if convention is Convention.LOCAL_WORLD_ALIGNED:
            m = self.model
            return pin.getFrameJacobian(m.model, m.data, self.frame_index, _LWA)
        return self.model.frame_jacobian(self.frame_index, convention)

    def __repr__(self) -> str:
        return f"FrameSensor({self.frame!r})"


class JointPositionSensor:
    """Positions of an effector's joints, rad or m, shape (effector.size,)."""

    def __init__(self, effector: Effector):
        self.effector = effector
        self.model = effector.model
        self.name = f"joints:{effector.name}"

    def positions(self) -> np.ndarray:
        return self.effector.positions(self.model.q)

    def __repr__(self) -> str:
        return f"JointPositionSensor({self.effector.name!r})"


class WrenchSensor:
    """A 6-axis wrench [fx, fy, fz, mx, my, mz] (N, N*m) at the origin of a named sensor frame.

    `source` is any callable returning the 6-vector, e.g. ``lambda: world.wrench()``. It is
    called at most once per `RobotModel.update` (the reading is cached for that cycle).
    `expressed_in` says which axes the source uses: "sensor" (the axes of `frame`, like a
    wrist F/T sensor) or "world". `reaction=True` means the wrench is the one the environment
    exerts on the robot (what a wrist F/T sensor reads, and the original Pivot Approach's
    convention); set False if the source gives the wrench the robot exerts on the environment.
    A reading with NaN/inf is passed through unchanged: controllers turn it into state '-'.
    """

    def __init__(
        self,
        model: RobotModel,
        frame: str,
        source: Callable[[], ArrayLike],
        *,
        expressed_in: Literal["sensor", "world"] = "sensor",
        reaction: bool = True,
    ):
        if expressed_in not in ("sensor", "world"):
            raise ValueError(f"expressed_in: must be 'sensor' or 'world', got {expressed_in!r}")
        if not callable(source):
            raise ValueError("source: must be a callable returning a 6-vector wrench")
        self.model = model
        self.frame = frame
        self.frame_index = model.frame_id(frame)
        self.source = source
        self.expressed_in = expressed_in
        self.reaction = reaction
        self.name = f"wrench:{frame}"
        self._cache_count = -1
        self._cache = np.zeros(6)

    def _read(self) -> np.ndarray:
        if self._cache_count != self.model.update_count:
            raw = np.asarray(self.source(), dtype=float).reshape(-1)
            if raw.shape != (6,):
                raise ValueError(
                    f"source of WrenchSensor({self.frame!r}): expected 6 values, got {raw.shape}"
                )
            self._cache = raw.copy()
            self._cache_count = self.model.update_count
        return self._cache

    def wrench_world(self) -> np.ndarray:
        """Wrench in world axes at the sensor origin, shape (6,)."""
        w = self._read()
        if self.expressed_in == "world":
            return w.copy()
        return _rotate_wrench(self.model.data.oMf[self.frame_index].rotation, w)

    def wrench_sensor(self) -> np.ndarray:
        """Wrench in the sensor frame's axes, shape (6,)."""
        w = self._read()
        if self.expressed_in == "sensor":
            return w.copy()
        return _rotate_wrench(self.model.data.oMf[self.frame_index].rotation.T, w)

    def wrench(self, expressed_in: str = WORLD) -> np.ndarray:
        """Wrench at the sensor origin in the axes of `expressed_in` ("world" or a frame name)."""
        if expressed_in == WORLD:
            return self.wrench_world()
        if expressed_in == self.frame:
            return self.wrench_sensor()
        R = self.model.data.oMf[self.model.frame_id(expressed_in)].rotation
        return _rotate_wrench(R.T, self.wrench_world())

    def jacobian(self) -> np.ndarray:
        """(6, nv) LOCAL_WORLD_ALIGNED Jacobian of the sensor frame (point of application)."""
        m = self.model
        return pin.getFrameJacobian(m.model, m.data, self.frame_index, _LWA)

    def __repr__(self) -> str:
        return f"WrenchSensor({self.frame!r}, expressed_in={self.expressed_in!r})"


def _rotate_wrench(R: np.ndarray, w: np.ndarray) -> np.ndarray:
    """[R f; R m]; a part holding NaN/inf stays NaN (undefined) instead of mixing axes."""
    out = np.full(6, np.nan)
    if np.isfinite(w[:3]).all():
        out[:3] = R @ w[:3]
    if np.isfinite(w[3:]).all():
        out[3:] = R @ w[3:]
    return out
