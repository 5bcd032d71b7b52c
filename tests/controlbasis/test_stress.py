"""Longer runs of the Must-show properties (marked slow: run by `pytest -m slow`)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import qpsolvers

from controlbasis import (
    QPResolver,
    WrenchSensor,
    force_controller,
    joint_limit_controller,
    moment_controller,
    pose_controller,
    posture_controller,
    subject_to,
)

from .conftest import SOLVERS, pose_error


@pytest.mark.slow
@pytest.mark.parametrize("solver", SOLVERS)
def test_pose_reaches_target_from_200_random_starts(arm, solver):
    rng = np.random.default_rng(2024)
    model, eff = arm.model, arm.effector
    ctrl = pose_controller(eff, arm.tip, gain=20.0)
    qp = QPResolver(eff, solver=solver)
    failures = []
    for _ in range(200):
        q_target = model.random_configuration(rng, 0.7)
        model.update(q_target)
        target = model.frame_pose(arm.tip)
        q = np.clip(q_target + rng.uniform(-0.6, 0.6, model.nq), model.position_lower,
                    model.position_upper)
        ctrl.reference = target
        for _ in range(800):
            result = qp.step(ctrl, q)
            q = result.q_next
            if result.state == "1":
                break
        err = pose_error(model, q, arm.tip, target)
        if err[0] > 1e-3 or err[1] > 1e-3:
            J = model.frame_jacobian(arm.tip)[:, eff.v_indices]
            failures.append((err, np.linalg.svd(J, compute_uv=False)[-1]))
    # local differential IK: a start whose path runs into a kinematic singularity may crawl
    # there (damped least squares); allow 1% such cases, and only at a singularity
    assert len(failures) <= 2, failures
    assert all(s_min < 1e-2 for _, s_min in failures), failures


@pytest.mark.slow
def test_20000_steps_random_targets_nan_bursts_never_violate_or_emit_nan(arm):
    rng = np.random.default_rng(99)
    model, eff = arm.model, arm.effector
    reading = {"w": np.zeros(6)}
    sensor = WrenchSensor(model, arm.wrist, lambda: reading["w"])
    pose = pose_controller(eff, arm.tip, gain=80.0)
    posture = posture_controller(eff, eff.positions(arm.home), gain=20.0)
    force = force_controller(eff, sensor, [5, 0, 0], gain=0.05, joints=arm.shoulder_elbow)
    moment = moment_controller(eff, sensor, [0, 1, 0], gain=0.05, joints=arm.wrist_joints)
    barrier = joint_limit_controller(eff, margin=0.05)
    controllers = [
        subject_to(barrier, subject_to(posture, pose, mode="task"), mode="task"),
        subject_to(posture, subject_to(moment, force, mode="gradient"), mode="gradient"),
    ]
    qps = [QPResolver(eff, solver=s) for s in qpsolvers.available_solvers if s in ("osqp", "daqp")]
    q = model.random_configuration(rng)
    lo, hi, vmax = eff.position_lower, eff.position_upper, eff.velocity_limit
    for k in range(20000):
        if k % 20 == 0:
            pose.reference = pin.SE3(pin.exp3(rng.normal(size=3)), rng.uniform(-1, 1, 3))
            posture.reference = eff.positions(model.random_configuration(rng, 1.2))
        burst = (k // 100) % 7 == 3
        reading["w"] = np.full(6, np.nan) if burst else rng.normal(scale=20.0, size=6)
        result = qps[k % 2].step(controllers[(k // 50) % 2], q)
        assert result.ok, result.reason
        assert np.all(np.isfinite(result.dq)) and np.all(np.isfinite(result.q_next))
        assert np.all(np.abs(result.dq) <= vmax * (1 + 1e-12))
        pos = eff.positions(result.q_next)
        assert np.all(pos >= lo - 1e-12) and np.all(pos <= hi + 1e-12)
        q = result.q_next
