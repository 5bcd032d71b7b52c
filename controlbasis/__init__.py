"""controlbasis: a robot-agnostic Control Basis on Pinocchio kinematics and a QP.

Pose control with a posture in its nullspace (see also README, "Write a controller")::

    model = RobotModel.load("panda")                       # or any URDF path
    arm = Effector(model, [f"panda_joint{i}" for i in range(1, 8)])
    pose = pose_controller(arm, "panda_hand_tcp", target_SE3)   # world frame
    qp = QPResolver(arm, dt=0.005)                           # osqp by default
    result = qp.step(subject_to(posture_controller(arm, q_ref), pose, mode="task"), q)
    q = result.q_next                                        # or send result.delta_q

Force dominant / moment subordinate on a wrist force-torque sensor, as the Pivot Approach's
Rotation state (references in the sensor frame; force by J^T on shoulder/elbow joints only,
moment by J^T on the wrist joints only)::

    model = RobotModel.from_urdf("hiro.urdf", locked_joints={"CHEST_JOINT0": 0.0, ...})
    arm = Effector(model, [f"RARM_JOINT{i}" for i in range(6)], name="rarm")
    wrist = WrenchSensor(model, "RARM_LINK5", lambda: world.wrench(), expressed_in="sensor")
    force = force_controller(arm, wrist, [10.0, 0.0, 0.25], gain=0.01,
                             joints=["RARM_JOINT0", "RARM_JOINT1", "RARM_JOINT2"])
    moment = moment_controller(arm, wrist, [0.0, 20.0, 0.0], gain=7e-4,
                               joints=["RARM_JOINT3", "RARM_JOINT4", "RARM_JOINT5"])
    rotation = subject_to(moment, force, mode="gradient")   # moment ◁ force
    qp = QPResolver(arm, dt=0.005)
    result = qp.step(rotation, q)       # result.delta_q: joint increments for this cycle
    result.state                        # "00", "10", "11", "-0", ... (force, moment)

Gains are per second: the original's per-cycle gains divide by dt (ForceGain 5e-5 -> 0.01,
MomentGain 3.5e-6 -> 7e-4 at 200 Hz). A sensed wrench is taken as the environment's wrench on
the robot (`WrenchSensor(reaction=True)`), so Delta q = +K J^T (f - f_ref) as in the original.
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
