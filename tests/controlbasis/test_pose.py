"""A pose controller through the QP reaches its target within 1 mm / 1 mrad (Must show)."""

from __future__ import annotations

import numpy as np
import pytest

from controlbasis import QPResolver, pose_controller

from .conftest import pose_error


@pytest.mark.parametrize("solver", ["osqp", "daqp"])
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
