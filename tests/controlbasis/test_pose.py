"""A pose controller through the QP reaches its target within 1 mm / 1 mrad (Must show)."""

from __future__ import annotations

import numpy as np
import pytest

from controlbasis import QPResolver, pose_controller

from .conftest import SOLVERS, pose_error


@pytest.mark.parametrize("solver", SOLVERS)
def test_pose_reaches_target_from_20_random_starts(arm, solver):
    rng = np.random.default_rng(42)
    model, eff = arm.model, arm.effector
    ctrl = pose_controller(eff, arm.tip, gain=20.0)
    qp = QPResolver(eff, dt=0.005, solver=solver)
    errors = []
    for _ in range(20):
        q_target = model.random_configuration(rng, 0.7)
        model.update(q_target)
        target = model.frame_pose(arm.tip)  # reachable by construction
        q = np.clip(q_target + rng.uniform(-0.6, 0.6, model.nq), model.position_lower,
                    model.position_upper)
        ctrl.reference = target
        for _ in range(600):
            result = qp.step(ctrl, q)
            assert result.ok, result.reason
            q = result.q_next
            if result.state == "1":
                break
        errors.append(pose_error(model, q, arm.tip, target))
    errors = np.array(errors)
    assert errors[:, 0].max() <= 1e-3, errors[:, 0]
    assert errors[:, 1].max() <= 1e-3, errors[:, 1]


def test_reference_in_a_named_frame_and_joints_outside_the_effector_held():
    from controlbasis import Effector, RobotModel

    model = RobotModel.load("ur5")
    arm = Effector(model, list(model.joint_names[:5]), name="five")  # wrist_3 held fixed
    q = np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.3])
    model.update(q)
    T_wb = model.frame_pose("base")  # rotated by pi about z in the URDF
    assert not np.allclose(T_wb.rotation, np.eye(3))
    goal_world = model.frame_position("tool0") + np.array([0.03, -0.02, 0.04])
    goal_in_base = T_wb.actInv(goal_world)
    from controlbasis import position_controller

    ctrl = position_controller(arm, "tool0", goal_in_base, reference_frame="base")
    qp = QPResolver(arm)
    for _ in range(400):
        result = qp.step(ctrl, q)
        q = result.q_next
    model.update(q)
    assert np.linalg.norm(model.frame_position("tool0") - goal_world) < 1e-4
    assert q[5] == 0.3 and result.dq.shape == (5,)


def test_full_panda_model_keeps_fingers_fixed(panda):
    ctrl = pose_controller(panda.effector, panda.tip)
    panda.model.update(panda.home)
    target = panda.model.frame_pose(panda.tip)
    target.translation = target.translation + 0.05
    ctrl.reference = target
    q = panda.home.copy()
    q[7:] = [0.02, 0.03]
    result = QPResolver(panda.effector).step(ctrl, q)
    assert np.array_equal(result.q_next[7:], [0.02, 0.03])
    assert np.linalg.norm(result.dq) > 0


def test_pose_reference_is_the_controllers_own_copy(panda):
    """Mutating the SE3 that was assigned, or the one the getter returns, changes nothing:
    the controller validated and keeps its own copy (assign again to change the target)."""
    model, eff = panda.model, panda.effector
    ctrl = pose_controller(eff, panda.tip, gain=20.0)
    model.update(panda.home)
    target = model.frame_pose(panda.tip)
    target.translation = target.translation + np.array([0.05, 0.0, 0.0])
    ctrl.reference = target
    before = ctrl.evaluate().dq.copy()
    target.translation = target.translation + np.array([0.0, 0.2, 0.0])
    ctrl.reference.translation = np.zeros(3)
    ctrl._previous_value = None
    assert np.array_equal(ctrl.evaluate().dq, before)
    assert np.allclose(ctrl.reference.translation, target.translation - [0.0, 0.2, 0.0])
