"""subject_to: task-mode nullspace exactness, priority under binding limits, gradient-mode
orthogonality, nesting (Must show)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controlbasis import (
    QPResolver,
    State,
    WrenchSensor,
    force_controller,
    orientation_controller,
    pose_controller,
    position_controller,
    posture_controller,
    subject_to,
)

from .conftest import SOLVERS


def _offset_target(arm, dp=(0.05, -0.03, -0.04)):
    arm.model.update(arm.home)
    target = arm.model.frame_pose(arm.tip)
    target.translation = target.translation + np.asarray(dp)
    return target


@pytest.mark.parametrize("solver", SOLVERS)
def test_task_mode_subordinate_leaves_pose_untouched(arm, solver):
    eff = arm.effector
    pose = pose_controller(eff, arm.tip, _offset_target(arm), gain=5.0)
    q_ref = eff.positions(arm.home) + 0.4  # posture pulls somewhere else entirely
    posture = posture_controller(eff, q_ref, gain=0.5)
    compound = subject_to(posture, pose, mode="task")
    qp = QPResolver(eff, solver=solver, skip_feasible=False)  # force a real QP solve
    q = arm.home.copy()
    worst_cmd = worst_qp = 0.0
    for _ in range(50):
        arm.model.update(q)
        cmd = compound.evaluate()
        dom = pose.evaluate()
        J = dom.task_rows
        dq_sub = cmd.dq - dom.dq  # the projected subordinate contribution
        assert np.linalg.norm(posture.evaluate().dq) > 0.1  # it really wants to move
        worst_cmd = max(worst_cmd, np.linalg.norm(J @ dq_sub))
        result = qp.step(compound, q)
        assert result.ok and result.solved
        lo, hi, _ = qp.bounds(q)
        assert np.all(cmd.dq > lo) and np.all(cmd.dq < hi)  # no limit binds here
        worst_qp = max(worst_qp, np.linalg.norm(J @ (result.dq - dom.dq)))
        q = result.q_next
    assert worst_cmd <= 1e-9
    assert worst_qp <= 1e-9


@pytest.mark.parametrize("solver", SOLVERS)
def test_dominant_keeps_priority_when_a_limit_binds(panda, solver):
    arm, eff = panda, panda.effector
    q = arm.home.copy()
    q[0] = eff.position_upper[0] - 1e-4  # joint 1 at its upper limit
    pose = pose_controller(eff, arm.tip, None, gain=5.0)
    arm.model.update(q)
    target = arm.model.frame_pose(arm.tip)
    target.translation = target.translation + np.array([0.0, -0.03, -0.03])
    pose.reference = target
    q_ref = eff.positions(q)
    q_ref[0] += 1.0  # the posture drives joint 1 straight into its limit
    posture = posture_controller(eff, q_ref, gain=5.0)
    compound = subject_to(posture, pose, mode="task")
    qp = QPResolver(eff, solver=solver)
    arm.model.update(q)
    cmd = compound.evaluate()
    dom = pose.evaluate()
    lo, hi, _ = qp.bounds(q)
    assert cmd.dq[0] > hi[0] + 1.0  # the unconstrained compound violates the limit
    result = qp.step(compound, q)
    assert result.ok and result.solved
    assert lo[0] - 1e-12 <= result.dq[0] <= hi[0] + 1e-12  # limit respected
    J, v_dom = dom.task_rows, dom.task_rows @ dom.dq
    residual_qp = np.linalg.norm(J @ result.dq - v_dom) / np.linalg.norm(v_dom)
    residual_clip = np.linalg.norm(J @ np.clip(cmd.dq, lo, hi) - v_dom) / np.linalg.norm(v_dom)
    # the dominant task is kept exactly (strict priority), while naive clipping breaks it
    assert residual_qp <= 1e-9
    assert residual_clip >= 1e-2
    # the subordinate is what gave way
    assert np.linalg.norm(result.dq - cmd.dq) > 0.5


def test_gradient_mode_subordinate_orthogonal_to_dominant_update(arm):
    eff = arm.effector
    model = arm.model
    model.update(arm.home)
    p0 = model.frame_position(arm.wrist)

    def wrench():
        return np.r_[-1000.0 * (model.frame_position(arm.wrist) - p0), np.zeros(3)]

    sensor = WrenchSensor(model, arm.wrist, wrench, expressed_in="world")
    force = force_controller(eff, sensor, [5.0, -3.0, 8.0], gain=0.05, reference_frame="world")
    posture = posture_controller(eff, eff.positions(arm.home) + 0.3, gain=1.0)
    compound = subject_to(posture, force, mode="gradient")
    model.update(arm.home)
    u = force.evaluate().dq
    raw = posture.evaluate().dq
    dq = compound.evaluate().dq
    projected = dq - u
    assert abs(u @ raw) > 1e-3 * np.linalg.norm(u) * np.linalg.norm(raw)  # overlap to remove
    assert abs(u @ projected) <= 1e-12 * np.linalg.norm(u) * np.linalg.norm(raw)
    # rank-1: only the component along u was removed
    expected = raw - u * (u @ raw) / (u @ u)
    assert np.allclose(projected, expected, atol=1e-14)


def test_nested_three_levels_task_and_gradient(panda):
    arm, eff = panda, panda.effector
    target = _offset_target(arm)
    pos = position_controller(eff, arm.tip, target.translation, gain=5.0)
    ori = orientation_controller(eff, arm.tip, target.rotation @ _rot_x(0.2), gain=5.0)
    posture = posture_controller(eff, eff.positions(arm.home) - 0.3)
    arm.model.update(arm.home)
    inner = subject_to(ori, pos, mode="task")
    outer = subject_to(posture, inner, mode="task")
    c_in, c_out = inner.evaluate(), outer.evaluate()
    J_pos, J_ori = pos.evaluate().task_rows, ori.evaluate().task_rows
    assert np.linalg.norm(J_pos @ (c_in.dq - pos.evaluate().dq)) <= 1e-9
    assert np.linalg.norm(J_pos @ (c_out.dq - c_in.dq)) <= 1e-9
    assert np.linalg.norm(J_ori @ (c_out.dq - c_in.dq)) <= 1e-9
    assert list(c_out.states) == [pos.name, ori.name, posture.name]
    assert len(c_out.state) == 3
    # gradient mode nested: the third update is orthogonal to both earlier updates
    g_in = subject_to(ori, pos, mode="gradient")
    g_out = subject_to(posture, g_in, mode="gradient")
    u1 = pos.evaluate().dq
    u2 = g_in.evaluate().dq - u1
    u3 = g_out.evaluate().dq - g_in.evaluate().dq
    scale = np.linalg.norm(u3) + 1e-300
    assert abs(u1 @ u2) <= 1e-12 * np.linalg.norm(u1) * np.linalg.norm(u2)
    assert abs(u1 @ u3) <= 1e-12 * np.linalg.norm(u1) * scale
    assert abs(u2 @ u3) <= 1e-12 * np.linalg.norm(u2) * scale


def test_compound_reports_member_states(panda):
    eff = panda.effector
    pose = pose_controller(eff, panda.tip, None)
    posture = posture_controller(eff, eff.positions(panda.home))
    compound = subject_to(posture, pose, mode="task")
    panda.model.update(panda.home)
    cmd = compound.evaluate()
    assert cmd.states[pose.name] is State.NO_REFERENCE
    assert cmd.state[0] == "X"
    with pytest.raises(ValueError, match="unique"):
        subject_to(posture, posture)
    with pytest.raises(ValueError, match="mode"):
        subject_to(posture, pose, mode="priority")


def _rot_x(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    st.integers(1, 6),
    st.integers(0, 2**32 - 1),
    st.floats(1e-3, 1e3),
)
def test_projections_hold_for_random_task_jacobians(rows, seed, scale):
    """Property: for any (possibly rank-deficient, badly scaled) dominant Jacobian, the task
    projection leaves J v unchanged and the gradient projection is orthogonal to u."""
    from controlbasis import ControlCommand
    from controlbasis.controller import _unit_row

    rng = np.random.default_rng(seed)
    n = 7
    J = rng.normal(size=(rows, n)) * scale
    if rows > 2:
        J[-1] = J[0] + 1e-3 * J[1]  # nearly dependent rows: the Cholesky path must hand over
    v = rng.normal(size=n)
    u = rng.normal(size=n)
    cmd = ControlCommand(u, "0", {}, J, lambda: _unit_row(u), gram=(J, J @ J.T))
    p = cmd.project_nullspace(v)
    assert np.linalg.norm(J @ p) <= 1e-9 * max(1.0, np.linalg.norm(J) * np.linalg.norm(v))
    U = cmd.update_rows
    q = v - U.T @ (U @ v)
    assert abs(u @ q) <= 1e-12 * np.linalg.norm(u) * np.linalg.norm(v)
