"""controlbasis: a robot-agnostic Control Basis on Pinocchio kinematics and a QP.

    model = RobotModel.load("panda")                       # or a URDF path
    arm = Effector(model, [f"panda_joint{i}" for i in range(1, 8)])
    pose = pose_controller(arm, "panda_hand_tcp", target_SE3)
    posture = posture_controller(arm, q_ref)
    qp = QPResolver(arm, dt=0.005)                           # osqp by default
    result = qp.step(subject_to(posture, pose, mode="task"), q)
    q = result.q_next                                        # or send result.delta_q
"""

from controlbasis.composition import Compound, nullspace_projector, subject_to
from controlbasis.controller import ControlCommand, Controller, State, pose_reference
from controlbasis.effector import Effector
from controlbasis.errors import ModelLoadError, UnknownNameError
from controlbasis.model import EXAMPLE_ROBOTS, Convention, RobotModel, example_robot_urdf
from controlbasis.potentials import (
    ForcePotential,
    JointLimitBarrier,
    MomentPotential,
    OrientationPotential,
    PosePotential,
    PositionPotential,
    PosturePotential,
    Potential,
    PotentialValue,
)
from controlbasis.primitives import (
    force_controller,
    joint_limit_controller,
    moment_controller,
    orientation_controller,
    pose_controller,
    position_controller,
    posture_controller,
    wrench_sensor,
)
from controlbasis.qp import QPResolver, StepResult, StepStatus
from controlbasis.sensors import WORLD, FrameSensor, JointPositionSensor, WrenchSensor

__all__ = [
    "Compound", "nullspace_projector", "subject_to",
    "ControlCommand", "Controller", "State", "pose_reference",
    "Effector", "ModelLoadError", "UnknownNameError",
    "EXAMPLE_ROBOTS", "Convention", "RobotModel", "example_robot_urdf",
    "ForcePotential", "JointLimitBarrier", "MomentPotential", "OrientationPotential",
    "PosePotential", "PositionPotential", "Potential", "PosturePotential", "PotentialValue",
    "force_controller", "joint_limit_controller", "moment_controller", "orientation_controller",
    "pose_controller", "position_controller", "posture_controller", "wrench_sensor",
    "QPResolver", "StepResult", "StepStatus",
    "WORLD", "FrameSensor", "JointPositionSensor", "WrenchSensor",
]
