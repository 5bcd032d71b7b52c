"""The same camera parts assembled by example-robot-data's Franka Panda with the Pivot
Approach templates: the control basis is reused on another robot description.

Only the robot changes: the Panda model comes from ``controlbasis`` (example-robot-data
URDF, fingers locked); the hand carries the male cover with the same mount as HIRO's
wrist (a "hand base" frame fixed on ``panda_hand`` whose x axis points up the forearm, like
HIRO's RARM_LINK5); the force primitive acts on the shoulder/elbow joints (panda_joint1-4)
and the moment primitive on the wrist joints (panda_joint5-7), as the original split; the
automaton, profile, waypoints, templates and logs are the HIRO ones (``pivot.trial.run_trial``
with a ``RobotSetup``).

The physics cell is ``robots.world.SnapWorld`` with its one kinematic method swapped for the
Panda's forward kinematics (``robots`` models no Panda): the hand chain, the parts, the
springs, the wrist sensor and the ground truth are unchanged. The HIRO body that SnapWorld
loads for pictures stays a massless, collision-free ghost and is not drawn here.

Run:  python examples/panda_snap.py [--seed N] [--out DIR]   (exit 0 on success)
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin

from controlbasis.effector import Effector
from controlbasis.model import RobotModel
from controlbasis.qp import QPResolver
from controlbasis.sensors import FrameSensor
from pivot.trial import RobotSetup, TrialConfig, run_trial
from pivot.waypoints import rot_from_rpy
from pivot.world import SENSOR_FRAME, TOOL_FRAME, HiroSnapWorld, default_parts

PANDA_JOINTS = [f"panda_joint{i}" for i in range(1, 8)]
# hand base (= HIRO's RARM_LINK5 frame) in panda_hand: x_base = -z_hand (up the forearm)
R_HAND_BASE = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
# HIRO's start pose of the TCP (hiro.md §6: the authors' initial posture)
START_TCP = ((0.31901, -0.17358, 0.05624), (0.18053, -1.45468, -0.24871))


def panda_model() -> RobotModel:
    """Panda with the fingers locked and the HIRO-compatible sensor and tool frames."""
    from robots.hiro import TCP_IN_RARM_LINK5

    base = RobotModel.from_example_robot_data(
        "panda", locked_joints={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0})
    m = base.model
    hand = m.frames[m.getFrameId("panda_hand")]
    X_base = hand.placement * pin.SE3(R_HAND_BASE, np.zeros(3))
    m.addFrame(pin.Frame(SENSOR_FRAME, hand.parentJoint, X_base, pin.FrameType.OP_FRAME))
    X_tool = X_base * pin.SE3(np.eye(3), np.asarray(TCP_IN_RARM_LINK5))
    m.addFrame(pin.Frame(TOOL_FRAME, hand.parentJoint, X_tool, pin.FrameType.OP_FRAME))
    return RobotModel(m)


def start_posture(model: RobotModel, arm: Effector) -> np.ndarray:
    """IK (the pose controller through the QP) to HIRO's start pose of the TCP."""
    from controlbasis.controller import Controller
    from controlbasis.potentials import PosePotential

    q = np.array([0.0, 0.3, 0.0, -2.0, 0.0, 2.3, 0.785])
    tcp = FrameSensor(model, TOOL_FRAME)
    pose = Controller(PosePotential(), tcp, arm, gain=0.5 / 0.005, mapping="pinv",
                      damping=1e-3)
    pose.reference = pin.SE3(rot_from_rpy(*START_TCP[1]), np.asarray(START_TCP[0]))
    qp = QPResolver(arm, 0.005)
    for _ in range(600):
        res = qp.step(pose, q)
        if not res.ok:
            raise RuntimeError(f"start-pose IK failed: {res.reason}")
        q = np.asarray(res.q_next, float)
    model.update(q)
    err = np.linalg.norm(tcp.position() - np.asarray(START_TCP[0]))
    if err > 1e-4:
        raise RuntimeError(f"start pose not reached ({err * 1e3:.2f} mm)")
    return q


class PandaCell(HiroSnapWorld):
    """The snap cell with the Panda's kinematics driving the hand (see the module doc)."""

    def __init__(self, model: RobotModel, arm: Effector):
        super().__init__(parts=default_parts(), lateral_compliance=True)
        self.pmodel, self.parm = model, arm
        self._fid = model.frame_id(SENSOR_FRAME)

    def reset(self, seed: int, q_arm_rad: np.ndarray) -> None:
        from robots.hiro import Q_INIT
        from robots.transforms import Pose
        from robots.world import SnapWorld, WorldConfig

        q15 = np.array(Q_INIT, float)
        q15[:7] = q_arm_rad  # the first seven slots carry the Panda joints
        pm, fid = self.pmodel, self._fid

        class _PandaConfig(WorldConfig):
            def validate(self) -> None:  # HIRO's joint limits do not apply to Panda slots
                q, self.q_init = self.q_init, np.array(Q_INIT, float)
                try:
                    super().validate()
                finally:
                    self.q_init = q

        class _PandaSnapWorld(SnapWorld):
            def _fk_l5(self, q: np.ndarray) -> Pose:
                pm.update(np.asarray(q, float)[:7])
                M = pm.data.oMf[fid]
                return Pose(M.rotation.copy(), M.translation.copy())

            def _sync_robot_body(self) -> None:  # the HIRO ghost is not posed
                pass

        if self._w is None:
            mount = None
            if self.lateral_compliance:
                from robots.parts import HandMount

                mount = HandMount(lateral_compliance=True)
            self._w = _PandaSnapWorld(parts=self.parts, mount=mount,
                                      config=_PandaConfig(q_init=q15, **self.settings))
            lo, hi = self.parm.position_lower, self.parm.position_upper
            self._w.q_lower[:7], self._w.q_upper[:7] = lo, hi
            self._w.v_max[:7] = self.parm.velocity_limit
        self._w.config.q_init = q15
        self._w.reset(seed)

    def step(self, q_arm_rad: np.ndarray) -> None:
        q15 = self._w.joint_positions()
        q15[:7] = q_arm_rad
        self._w.step(q15)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None, help="also write the lab-format logs")
    args = ap.parse_args(argv)
    model = panda_model()
    arm = Effector(model, PANDA_JOINTS, name="panda")
    q0 = start_posture(model, arm)
    robot = RobotSetup(model, arm, PANDA_JOINTS[:4], PANDA_JOINTS[4:], q0)
    cell = PandaCell(model, arm)
    try:
        r = run_trial(TrialConfig(out_dir=args.out, seed=args.seed, max_time_s=24.0),
                      world=cell, robot=robot)
    finally:
        cell.close()
    print(f"Panda, Pivot Approach: states {[(n, round(t, 3)) for n, t in r.state_times]}")
    print(f"hooks engaged {r.ground_truth['hooks_engaged']}/4, end: {r.end_reason}")
    print(f"outcome (ground truth): {r.outcome.upper()}")
    return 0 if r.success else 1


if __name__ == "__main__":
    sys.exit(main())
