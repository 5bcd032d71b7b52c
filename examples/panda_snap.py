"""The same camera parts assembled by example-robot-data's Franka Panda with the Pivot
Approach templates: the control basis is reused on another robot description.

What changes with the robot, and nothing else:

* the model: the Panda from example-robot-data through ``controlbasis`` (fingers locked),
  its base (panda_link0) on a pedestal at the table-top height 0.6 m behind the tray, so
  that the cell's start pose and tilted approach lie in the arm's comfortable planar
  posture (joints 2, 4, 6 along the world y axis: the pivot is mainly a wrist-pitch motion);
* the mount: the male cover hangs from ``panda_hand`` with the same mount as on HIRO's
  wrist: a hand-base frame (the sensor frame ``r_wrist_ft``) whose x axis points up the
  forearm (-z of the hand) and whose z axis points backward (-x of the hand), and the TCP
  ``r_tool`` at HIRO's offset from it;
* the joint masks of the original split: the force primitive on the shoulder/elbow joints
  (panda_joint1-4), the moment primitive on the wrist joints (panda_joint5-7);
* the gains, in the profile ``panda`` (:data:`PANDA_PROFILE`, derived from ``paper``);
* the start posture: the HIRO cell's start pose of the TCP, reached by the pose controller
  through the QP.

The automaton, references, thresholds, waypoints, templates and logs are the HIRO ones
(``pivot.trial.run_trial`` with a ``RobotSetup``); the cell is ``pivot.world.ArmSnapWorld``:
the same tray, parts, wrist compliance, sensor and ground truth, the hand held at the
Panda's hand-base pose.

Run:  python examples/panda_snap.py [--seed N] [--out DIR]   (exit 0 on success)
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin

from controlbasis.controller import Controller
from controlbasis.effector import Effector
from controlbasis.model import RobotModel
from controlbasis.potentials import PosePotential
from controlbasis.qp import QPResolver
from controlbasis.sensors import FrameSensor
from pivot.profiles import PAPER, PivotProfile
from pivot.trial import RobotSetup, TrialConfig, TrialResult, run_trial
from pivot.waypoints import rot_from_rpy
from pivot.world import SENSOR_FRAME, TOOL_FRAME, ArmSnapWorld

PANDA_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FORCE_JOINTS = PANDA_JOINTS[:4]  # shoulder and elbow
MOMENT_JOINTS = PANDA_JOINTS[4:]  # wrist
# hand base (the role of HIRO's RARM_LINK5) in panda_hand: x_base = -z_hand (up the forearm),
# z_base = -x_hand (backward: HIRO's z_S at the nominal attitude), y_base = -y_hand
R_HAND_BASE = np.array([[0.0, 0.0, -1.0], [0.0, -1.0, 0.0], [-1.0, 0.0, 0.0]])
# TCP (the cover's pivot point) in the hand base: HIRO's ePh (hiro.md §5.3)
TCP_IN_HAND_BASE = (-0.051, 0.002, -0.0225)
# Panda base (panda_link0) in the cell's world W (tray frame F at (0.31071, -0.17180, 0.05075))
BASE_IN_W = (-0.281, -0.1756, 0.0365)
# the IK starts from that planar posture (q1 = q3 = q5 = 0, the hand's x forward)
Q_SEED = (0.0, 0.7, 0.0, -2.0, 0.0, 2.58, 0.785)
# the HIRO cell's start pose of the TCP (hiro.md §6: the authors' initial posture), W
START_TCP_XYZ_RPY = ((0.31901, -0.17358, 0.05624), (0.18053, -1.45468, -0.24871))

PANDA_PROFILE: PivotProfile = PAPER.replace(
    name="panda",
    description=(
        "paper, on example-robot-data's Panda: the force gain of Rotation and Snap 2.0e-5 "
        "rad/(N m) per cycle over panda_joint1-4 (HIRO 5.0e-5 over RARM_JOINT0-2); moment "
        "gains, references and thresholds as paper."
    ),
    rotation=dataclasses.replace(PAPER.rotation, k_force=2.0e-5),
    snap=dataclasses.replace(PAPER.snap, k_force=2.0e-5),
    deviations_from_source=(
        *PAPER.deviations_from_source,
        "panda: K_F 2.0e-5 in Rotation and Snap. The Jacobian-transpose force loop runs over "
        "four Panda joints whose lever arms to the TCP are longer than HIRO's three (shoulder "
        "0.6 m from the tray); with HIRO's 5e-5 the contact force oscillates between 0 and "
        "27 N at ~1 Hz and the cover bounces on the tray (measured); 2e-5 holds it steady.",
    ),
)


def panda_model() -> RobotModel:
    """The Panda (fingers locked) on its pedestal, with the cell's sensor and tool frames."""
    base = RobotModel.from_example_robot_data(
        "panda", locked_joints={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0})
    m = base.model
    j1 = m.getJointId("panda_joint1")
    m.jointPlacements[j1] = pin.SE3(np.eye(3), np.asarray(BASE_IN_W)) * m.jointPlacements[j1]
    hand = m.frames[m.getFrameId("panda_hand")]
    X_base = hand.placement * pin.SE3(R_HAND_BASE, np.zeros(3))
    m.addFrame(pin.Frame(SENSOR_FRAME, hand.parentJoint, X_base, pin.FrameType.OP_FRAME))
    X_tool = X_base * pin.SE3(np.eye(3), np.asarray(TCP_IN_HAND_BASE))
    m.addFrame(pin.Frame(TOOL_FRAME, hand.parentJoint, X_tool, pin.FrameType.OP_FRAME))
    return RobotModel(m)


def start_posture(model: RobotModel, arm: Effector, tol_m: float = 1e-4) -> np.ndarray:
    """IK (the pose controller through the QP, under the Panda's limits) from
    :data:`Q_SEED` to the cell's start pose of the TCP; joint angles, rad."""
    q = np.array(Q_SEED, float)
    tcp = FrameSensor(model, TOOL_FRAME)
    pose = Controller(PosePotential(), tcp, arm, gain=0.5 / 0.005, mapping="pinv",
                      damping=1e-3)
    xyz, rpy = START_TCP_XYZ_RPY
    pose.reference = pin.SE3(rot_from_rpy(*rpy), np.asarray(xyz))
    qp = QPResolver(arm, 0.005)
    for _ in range(600):
        res = qp.step(pose, q)
        if not res.ok:
            raise RuntimeError(f"start-pose IK failed: {res.reason}")
        q = np.asarray(res.q_next, float)
    model.update(q)
    err = float(np.linalg.norm(tcp.position() - np.asarray(xyz)))
    if err > tol_m:
        raise RuntimeError(f"start pose not reached ({err * 1e3:.2f} mm)")
    return q


def run_panda_trial(seed: int = 0, out_dir: Path | None = None, dx: float = 0.0,
                    dy: float = 0.0, dyaw: float = 0.0) -> TrialResult:
    """One Pivot Approach trial on the Panda (the ``panda`` profile)."""
    model = panda_model()
    arm = Effector(model, list(PANDA_JOINTS), name="panda")
    q0 = start_posture(model, arm)
    robot = RobotSetup(model, arm, FORCE_JOINTS, MOMENT_JOINTS, q0)
    profile = PANDA_PROFILE.replace(initial_posture=tuple(float(v) for v in q0))
    cell = ArmSnapWorld(model, arm)
    try:
        return run_trial(TrialConfig(out_dir=out_dir, seed=seed, dx=dx, dy=dy, dyaw=dyaw,
                                     profile=profile), world=cell, robot=robot)
    finally:
        cell.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None, help="also write the lab-format logs")
    args = ap.parse_args(argv)
    if args.out is not None and args.out.exists():
        ap.error(f"--out: {args.out} exists; the trial folder must be new")
    r = run_panda_trial(args.seed, args.out)
    print(f"Panda, Pivot Approach (profile {r.profile.name}): states "
          f"{[(n, round(t, 3)) for n, t in r.state_times]}")
    print(f"hooks engaged {r.ground_truth['hooks_engaged']}/4, end: {r.end_reason}, "
          f"{r.duration_s:.2f} s simulated in {r.wall_s:.1f} s")
    print(f"outcome (ground truth): {r.outcome.upper()}")
    return 0 if r.success else 1


if __name__ == "__main__":
    sys.exit(main())
