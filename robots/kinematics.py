"""Forward and inverse kinematics of our HIRO URDF with Pinocchio (the same model the world
uses to place the hand). Joint vectors are 15 values in `hiro.JOINT_NAMES` order (rad);
poses are in the WAIST/world frame W (m)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from robots import hiro
from robots.transforms import Pose


class HiroKinematics:
    """FK of any URDF frame and a damped-least-squares IK of one frame with one arm."""

    def __init__(self, urdf_path: str | None = None):
        self.model = pin.buildModelFromUrdf(str(urdf_path or hiro.hiro_urdf_path()))
        self.data = self.model.createData()
        self._qidx = np.array([self.model.joints[self.model.getJointId(n)].idx_q
                               for n in hiro.JOINT_NAMES])
        self._vidx = np.array([self.model.joints[self.model.getJointId(n)].idx_v
                               for n in hiro.JOINT_NAMES])
        self.lower, self.upper, _ = hiro.joint_limits()

    def _frame(self, frame: str) -> int:
        fid = self.model.getFrameId(frame)
        if fid >= self.model.nframes:
            raise ValueError(f"frame: unknown frame {frame!r}")
        return fid

    def pin_q(self, q15: Sequence[float]) -> np.ndarray:
        q = np.zeros(self.model.nq)
        q[self._qidx] = np.asarray(q15, dtype=float)
        return q

    def fk(self, frame: str, q15: Sequence[float]) -> Pose:
        fid = self._frame(frame)
        pin.forwardKinematics(self.model, self.data, self.pin_q(q15))
        M = pin.updateFramePlacement(self.model, self.data, fid)
        return Pose(M.rotation.copy(), M.translation.copy())

    def ik(self, frame: str, target: Pose, q_start: Sequence[float],
           joints: Sequence[int] = hiro.RARM_INDICES, tol: float = 1e-9,
           max_iter: int = 200, damping: float = 1e-6) -> np.ndarray:
        """Joint vector that puts `frame` at `target` (position and orientation), moving only
        `joints` (indices into JOINT_NAMES; default the right arm). Raises RuntimeError when it
        does not converge within the joint limits."""
        fid = self._frame(frame)
        q = np.asarray(q_start, dtype=float).copy()
        cols = self._vidx[list(joints)]
        target_se3 = pin.SE3(target.R, target.p)
        for _ in range(max_iter):
            qp = self.pin_q(q)
            pin.forwardKinematics(self.model, self.data, qp)
            M = pin.updateFramePlacement(self.model, self.data, fid)
            err = pin.log6(M.actInv(target_se3)).vector          # in the frame (LOCAL)
            if float(err @ err) < tol * tol:
                return q
            J = pin.computeFrameJacobian(self.model, self.data, qp, fid, pin.LOCAL)[:, cols]
            dq = J.T @ np.linalg.solve(J @ J.T + damping * np.eye(6), err)
            q[list(joints)] = np.clip(q[list(joints)] + dq, self.lower[list(joints)],
                                      self.upper[list(joints)])
        raise RuntimeError(f"ik: {frame} did not reach {target} "
                           f"(residual {np.linalg.norm(err):.3g})")
