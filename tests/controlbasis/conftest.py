"""Fixtures for controlbasis tests: example-robot-data Panda and UR5 with their arm effectors."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest
import qpsolvers

from controlbasis import Effector, RobotModel


@dataclass
class Arm:
    name: str
    model: RobotModel
    effector: Effector
    tip: str  # end-effector frame for pose tasks
    wrist: str  # wrench sensor frame
    shoulder_elbow: list[str]
    wrist_joints: list[str]
    home: np.ndarray  # a comfortable configuration away from limits and singularities


def make_arm(name: str) -> Arm:
    if name == "panda":
        model = RobotModel.load("panda")
        joints = [f"panda_joint{i}" for i in range(1, 8)]
        home = model.neutral()
        home[:7] = [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8]
        return Arm(name, model, Effector(model, joints, name="arm"), "panda_hand_tcp",
                   "panda_link7", joints[:4], joints[4:], home)
    model = RobotModel.load("ur5")
    joints = list(model.joint_names)
    home = np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.0])
    return Arm(name, model, Effector(model, joints, name="arm"), "tool0", "wrist_3_link",
               joints[:3], joints[3:], home)


@pytest.fixture(params=["panda", "ur5"])
def arm(request) -> Arm:
    return make_arm(request.param)


@pytest.fixture
def panda() -> Arm:
    return make_arm("panda")


def pose_error(model: RobotModel, q: np.ndarray, frame: str, target: pin.SE3) -> tuple:
    """(position error m, orientation error rad) of `frame` at q against target."""
    model.update(q)
    T = model.frame_pose(frame)
    return (
        float(np.linalg.norm(T.translation - target.translation)),
        float(np.linalg.norm(pin.log3(target.rotation.T @ T.rotation))),
    )


#: QP solvers every resolver test runs with (daqp comes with the [test] extra)
SOLVERS = [
    "osqp",
    pytest.param("daqp", marks=pytest.mark.skipif(
        "daqp" not in qpsolvers.available_solvers, reason="daqp not installed")),
]
