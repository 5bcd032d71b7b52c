"""Robot kinematic model on Pinocchio: frames and joints by name, FK, frame Jacobians, limits.

A `RobotModel` wraps a `pinocchio.Model` and one `pinocchio.Data`. Call `update(q)` once per
control cycle; every sensor and controller then reads the kinematics of that configuration.
"""

from __future__ import annotations

import importlib.metadata
import math
from collections.abc import Mapping, Sequence
from enum import StrEnum
from functools import cache
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from controlbasis.errors import ModelLoadError, UnknownNameError
from controlbasis.validation import as_vector

__all__ = ["Convention", "RobotModel", "EXAMPLE_ROBOTS", "example_robot_urdf"]


class Convention(StrEnum):
    """Frame-Jacobian conventions of Pinocchio (which frame the 6-D velocity is expressed in).

    - LOCAL: the frame's own axes, at its origin (body twist).
    - WORLD: world axes, at the world origin (spatial twist).
    - LOCAL_WORLD_ALIGNED: world axes, at the frame's origin (linear rows are d p_frame / dt).
    """

    LOCAL = "local"
    WORLD = "world"
    LOCAL_WORLD_ALIGNED = "local_world_aligned"

    @property
    def pinocchio(self) -> pin.ReferenceFrame:
        return _PIN_FRAMES[self]


_PIN_FRAMES = {
    Convention.LOCAL: pin.ReferenceFrame.LOCAL,
    Convention.WORLD: pin.ReferenceFrame.WORLD,
    Convention.LOCAL_WORLD_ALIGNED: pin.ReferenceFrame.LOCAL_WORLD_ALIGNED,
}

#: example-robot-data names -> URDF path inside its `robots/` folder.
EXAMPLE_ROBOTS: dict[str, str] = {
    "panda": "panda_description/urdf/panda.urdf",
    "ur3": "ur_description/urdf/ur3_robot.urdf",
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "ur5_limited": "ur_description/urdf/ur5_joint_limited_robot.urdf",
    "ur10": "ur_description/urdf/ur10_robot.urdf",
    "kinova": "kinova_description/robots/kinova.urdf",
    "z1": "z1_description/urdf/z1.urdf",
}


@cache
def _example_robot_data_root() -> Path:
    """The installed `share/example-robot-data` folder (example-robot-data >= 6 has no loader)."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:
        raise ModelLoadError("example-robot-data is not installed") from exc
    for file in dist.files or ():
        parts = Path(str(file)).parts
        if "example-robot-data" in parts and "robots" in parts:
            i = parts.index("example-robot-data")
            root = Path(str(dist.locate_file(Path(*parts[: i + 1]))))
            if (root / "robots").is_dir():
                return root
    raise ModelLoadError("example-robot-data: share/example-robot-data/robots not found")


def example_robot_urdf(name: str) -> tuple[Path, Path]:
    """(URDF path, package dir for `package://` mesh URIs) of an example-robot-data robot."""
    if name not in EXAMPLE_ROBOTS:
        raise UnknownNameError("example-robot-data robot", name, EXAMPLE_ROBOTS)
    root = _example_robot_data_root()
    return root / "robots" / EXAMPLE_ROBOTS[name], root.parent


class RobotModel:
    """Kinematic model of a fixed-base robot.

    Joint-space vectors are in Pinocchio order: `q` has `nq` entries, velocities `nv`.
    `joint_names` lists the movable joints in that order (the "universe" joint excluded).
    Positions in metres, angles in radians, velocities in rad/s (or m/s for prismatic joints).
    """

    def __init__(
        self,
        model: pin.Model,
        *,
        urdf_path: Path | None = None,
        package_dirs: Sequence[Path] = (),
    ):
        self.model = model
        self.data = model.createData()
        self._oMf = self.data.oMf  # the frame-placement vector (reading it anew costs ~1 us)
        self.urdf_path = urdf_path
        self.package_dirs = tuple(package_dirs)
        self.joint_names: tuple[str, ...] = tuple(model.names[1:])
        self.frame_names: tuple[str, ...] = tuple(f.name for f in model.frames)
        self._frame_ids = {}
        for i, f in enumerate(model.frames):
            self._frame_ids.setdefault(f.name, i)
        self._joint_ids = {n: i for i, n in enumerate(model.names) if i > 0}
        self._q_shape = (model.nq,)
        self.q = pin.neutral(model)
        #: incremented by every `update`; sensors use it to read their source once per cycle
        self.update_count = 0
        self.update(self.q)

    # ---------------------------------------------------------------- construction
    @classmethod
    def from_urdf(
        cls,
        urdf_path: str | Path,
        *,
        locked_joints: Mapping[str, float] | None = None,
        package_dirs: Sequence[str | Path] = (),
    ) -> RobotModel:
        """Model from a URDF file.

        `locked_joints` maps joint names to the value (rad or m) at which they are frozen; they
        are removed from the model (Pinocchio's reduced model), e.g. HIRO's chest, head and left
        arm while the right arm is controlled. `package_dirs` resolve `package://` mesh URIs
        (only needed by users building geometry; kinematics never read meshes).
        """
        path = Path(urdf_path)
        if not path.is_file():
            raise FileNotFoundError(f"URDF file not found: {path}")
        try:
            model = pin.buildModelFromUrdf(str(path))
        except Exception as exc:  # Pinocchio raises RuntimeError/ValueError on parse errors
            raise ModelLoadError(f"{path}: not a valid URDF ({str(exc).strip()[:200]})") from exc
        if locked_joints:
            model = _reduce(model, locked_joints)
        return cls(model, urdf_path=path, package_dirs=[Path(p) for p in package_dirs])

    @classmethod
    def from_example_robot_data(
        cls, name: str, *, locked_joints: Mapping[str, float] | None = None
    ) -> RobotModel:
        """Model of an example-robot-data robot by name (see `EXAMPLE_ROBOTS`: panda, ur5, ...)."""
        urdf, package_dir = example_robot_urdf(name)
        return cls.from_urdf(urdf, locked_joints=locked_joints, package_dirs=[package_dir])

    @classmethod
    def load(cls, name_or_path: str | Path, **kwargs) -> RobotModel:
        """A URDF path (anything ending in .urdf or an existing file) or an example robot name."""
        text = str(name_or_path)
        if text.endswith(".urdf") or Path(text).exists():
            return cls.from_urdf(text, **kwargs)
        return cls.from_example_robot_data(text, **kwargs)

    # ---------------------------------------------------------------- names
    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def nv(self) -> int:
        return self.model.nv

    def frame_id(self, name: str) -> int:
        """Pinocchio frame index of `name`; UnknownNameError listing the closest names."""
        try:
            return self._frame_ids[name]
        except KeyError:
            raise UnknownNameError("frame", name, self.frame_names) from None

    def joint_id(self, name: str) -> int:
        """Pinocchio joint index of `name`; UnknownNameError listing the closest names."""
        try:
            return self._joint_ids[name]
        except KeyError:
            raise UnknownNameError("joint", name, self.joint_names) from None

    def joint_v_index(self, name: str) -> int:
        """Index of a 1-DoF joint in velocity vectors."""
        joint = self.model.joints[self.joint_id(name)]
        if joint.nv != 1:
            raise ValueError(f"joint {name!r}: has {joint.nv} DoF; only 1-DoF joints are supported")
        return joint.idx_v

    def joint_q_index(self, name: str) -> int | None:
        """Index of a 1-DoF joint in `q`, or None for joints with nq != 1 (continuous)."""
        joint = self.model.joints[self.joint_id(name)]
        return joint.idx_q if joint.nq == 1 else None

    # ---------------------------------------------------------------- limits
    @property
    def position_lower(self) -> np.ndarray:
        """Lower joint position limits, shape (nq,), rad or m (-inf where unlimited)."""
        return _finite_or(self.model.lowerPositionLimit, -np.inf)

    @property
    def position_upper(self) -> np.ndarray:
        """Upper joint position limits, shape (nq,), rad or m (+inf where unlimited)."""
        return _finite_or(self.model.upperPositionLimit, np.inf)

    @property
    def velocity_limit(self) -> np.ndarray:
        """Joint speed limits, shape (nv,), rad/s or m/s (+inf where the URDF gives none or 0)."""
        v = np.array(self.model.velocityLimit, dtype=float)
        v[~(v > 0)] = np.inf
        return v

    # ---------------------------------------------------------------- configurations
    def neutral(self) -> np.ndarray:
        """Pinocchio's neutral configuration (zeros for revolute joints), shape (nq,)."""
        return pin.neutral(self.model)

    def configuration(
        self, values: Mapping[str, float], base: ArrayLike | None = None
    ) -> np.ndarray:
        """A configuration `q` from {joint name: value}; other joints from `base` (or neutral)."""
        q = self.neutral() if base is None else as_vector(base, self.nq, "base")
        for name, value in values.items():
            iq = self.joint_q_index(name)
            if iq is None:
                raise ValueError(f"joint {name!r}: not a 1-DoF position joint")
            q[iq] = float(value)
        return q

    def random_configuration(self, rng: np.random.Generator, shrink: float = 1.0) -> np.ndarray:
        """A uniform random configuration within limits shrunk about their middle by `shrink`."""
        lo, hi = self.position_lower, self.position_upper
        lo = np.where(np.isfinite(lo), lo, -np.pi)
        hi = np.where(np.isfinite(hi), hi, np.pi)
        mid, half = (lo + hi) / 2, (hi - lo) / 2 * shrink
        return rng.uniform(mid - half, mid + half)

    # ---------------------------------------------------------------- kinematics
    def update(self, q: ArrayLike) -> None:
        """Forward kinematics, joint Jacobians and frame placements at `q` (shape (nq,))."""
        if not (type(q) is np.ndarray and q.shape == self._q_shape and q.dtype == _FLOAT):
            q = as_vector(q, self.model.nq, "q")
        self.q = q = q.copy()
        self.update_count += 1
        #: False when q holds NaN/inf: kinematic sensors then read as undefined (state '-')
        self.q_finite = math.isfinite(sum(q.tolist()))
        # one pass computes every joint Jacobian; each frame Jacobian is then a cheap read
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)

    def frame_pose(self, frame: str | int) -> pin.SE3:
        """Pose of `frame` in the world at the last `update` (a copy)."""
        fid = frame if isinstance(frame, int) else self.frame_id(frame)
        return pin.SE3(self.data.oMf[fid])

    def frame_position(self, frame: str | int) -> np.ndarray:
        """Origin of `frame` in world coordinates, m, shape (3,)."""
        fid = frame if isinstance(frame, int) else self.frame_id(frame)
        return self.data.oMf[fid].translation.copy()

    def frame_rotation(self, frame: str | int) -> np.ndarray:
        """R_WF: rotation of `frame` in the world (columns = frame axes in world), (3, 3)."""
        fid = frame if isinstance(frame, int) else self.frame_id(frame)
        return self.data.oMf[fid].rotation.copy()

    def frame_jacobian(
        self, frame: str | int, convention: Convention | str = Convention.LOCAL_WORLD_ALIGNED
    ) -> np.ndarray:
        """Frame Jacobian, shape (6, nv): rows 0-2 linear, 3-5 angular, in `convention`."""
        fid = frame if isinstance(frame, int) else self.frame_id(frame)
        rf = Convention(convention).pinocchio
        return pin.getFrameJacobian(self.model, self.data, fid, rf)

    def integrate(self, q: ArrayLike, v: ArrayLike, dt: float) -> np.ndarray:
        """q (+) v*dt on the configuration manifold (plain addition for revolute/prismatic)."""
        return pin.integrate(self.model, np.asarray(q, float), np.asarray(v, float) * dt)

    def __repr__(self) -> str:
        src = self.urdf_path.name if self.urdf_path else "pinocchio.Model"
        return f"RobotModel({src}, nq={self.nq}, nv={self.nv})"


_FLOAT = np.dtype(float)


def _finite_or(values: np.ndarray, fill: float) -> np.ndarray:
    arr = np.array(values, dtype=float)
    arr[~np.isfinite(arr) | (np.abs(arr) >= 1e10)] = fill
    return arr


def _reduce(model: pin.Model, locked: Mapping[str, float]) -> pin.Model:
    names = list(model.names)
    q_ref = pin.neutral(model)
    ids = []
    for name, value in locked.items():
        if name not in names[1:]:
            raise UnknownNameError("joint", name, names[1:])
        jid = names.index(name)
        joint = model.joints[jid]
        if joint.nq != 1:
            raise ValueError(f"locked_joints[{name!r}]: only 1-DoF joints can be locked at a value")
        q_ref[joint.idx_q] = float(value)
        ids.append(jid)
    return pin.buildReducedModel(model, ids, q_ref)
