"""No joint-position or velocity-limit violation over 1000 random targets through the QP."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from controlbasis import (
    QPResolver,
    joint_limit_controller,
    pose_controller,
    posture_controller,
    subject_to,
)

from .conftest import SOLVERS


@pytest.mark.parametrize("solver", SOLVERS)
def test_no_limit_violation_over_1000_random_targets(arm, solver):
    rng = np.random.default_rng(7)
    model, eff = arm.model, arm.effector
    pose = pose_controller(eff, arm.tip, gain=60.0)  # aggressive: velocity limits saturate
    posture = posture_controller(eff, eff.positions(arm.home), gain=10.0)
    barrier = joint_limit_controller(eff, margin=0.05)
    controller = subject_to(barrier, subject_to(posture, pose, mode="task"), mode="task")
    qp = QPResolver(eff, dt=0.005, solver=solver)
    q = model.random_configuration(rng)
    lo, hi, vmax = eff.position_lower, eff.position_upper, eff.velocity_limit
    solved = 0
    for _ in range(1000):
        # random target frames: mostly unreachable combinations of position and attitude
        target = pin.SE3(pin.exp3(rng.normal(size=3)), rng.uniform(-1.0, 1.0, 3))
        pose.reference = target
        posture.reference = eff.positions(model.random_configuration(rng, 1.2))
        for _ in range(3):
            result = qp.step(controller, q)
            assert result.ok, result.reason
            assert np.all(np.isfinite(result.dq))
            assert np.all(np.abs(result.dq) <= vmax * (1 + 1e-12))
            pos = eff.positions(result.q_next)
            assert np.all(pos >= lo - 1e-12) and np.all(pos <= hi + 1e-12)
            assert np.allclose(result.delta_q, result.dq * 0.005)
            solved += result.solved
            q = result.q_next
    assert solved > 500  # limits were really active, not skipped
