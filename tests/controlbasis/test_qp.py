"""QPResolver internals: the exact box active-set fallback and the persistent osqp problem."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers

from controlbasis import QPResolver, pose_controller, posture_controller, subject_to
from controlbasis.qp import _box_active_set

from .conftest import SOLVERS


def _kkt_ok(P, c, lo, hi, x, tol=1e-8):
    g = P @ x + c
    free = (x > lo + tol) & (x < hi - tol)
    return (
        np.all(x >= lo - 1e-12) and np.all(x <= hi + 1e-12)
        and np.all(np.abs(g[free]) <= tol * (1 + np.abs(g).max()))
        and np.all(g[x <= lo + tol] >= -tol * (1 + np.abs(g).max()))
        and np.all(g[x >= hi - tol] <= tol * (1 + np.abs(g).max()))
    )


def test_box_active_set_is_exact_on_random_problems():
    rng = np.random.default_rng(5)
    for _ in range(500):
        n = int(rng.integers(1, 10))
        A = rng.normal(size=(n + 2, n)) * rng.uniform(0.01, 100)
        P = A.T @ A + 1e-6 * np.eye(n)
        c = rng.normal(size=n) * rng.uniform(0.1, 100)
        lo, hi = -rng.uniform(0, 2, n), rng.uniform(0, 2, n)
        x = _box_active_set(P, c, lo, hi)
        assert x is not None and _kkt_ok(P, c, lo, hi, x)


def _compound_at_a_binding_limit(panda):
    """Posture subject to pose with joint 0 just below its upper limit and both tasks pulling
    past it: (compound, q)."""
    eff = panda.effector
    q = panda.home.copy()
    q[0] = eff.position_upper[0] - 1e-4
    panda.model.update(q)
    target = panda.model.frame_pose(panda.tip)
    target.translation = target.translation + np.array([0.0, -0.03, -0.03])
    q_ref = eff.positions(q)
    q_ref[0] += 1.0
    compound = subject_to(posture_controller(eff, q_ref, gain=5.0),
                          pose_controller(eff, panda.tip, target, gain=5.0), mode="task")
    return compound, q


def test_solver_failure_is_recovered_by_the_fallback(panda, monkeypatch):
    eff = panda.effector
    compound, q = _compound_at_a_binding_limit(panda)
    reference = QPResolver(eff).step(compound, q)
    qp = QPResolver(eff)
    monkeypatch.setattr(qp, "_solve_qp", lambda *a: (None, "maximum iterations reached"))
    result = qp.step(compound, q)
    assert result.ok and "fallback" in result.reason and "maximum iterations" in result.reason
    assert np.allclose(result.dq, reference.dq, atol=1e-9)


@pytest.mark.skipif("daqp" not in qpsolvers.available_solvers, reason="daqp not installed")
def test_osqp_problem_is_built_once_and_agrees_with_daqp(panda):
    eff = panda.effector
    pose = pose_controller(eff, panda.tip, gain=60.0)
    ctrl = subject_to(posture_controller(eff, eff.positions(panda.home), gain=5.0), pose,
                      mode="task")
    qp_o = QPResolver(eff, solver="osqp", skip_feasible=False)
    qp_d = QPResolver(eff, solver="daqp", skip_feasible=False)
    rng = np.random.default_rng(11)
    q = panda.home.copy()
    built = None
    for k in range(100):
        panda.model.update(panda.home)
        target = panda.model.frame_pose(panda.tip)
        target.translation = target.translation + rng.uniform(-0.3, 0.3, 3)
        pose.reference = target
        r_o, r_d = qp_o.step(ctrl, q), qp_d.step(ctrl, q)
        assert r_o.ok and r_d.ok
        assert np.allclose(r_o.dq, r_d.dq, atol=1e-6)
        if k == 0:
            built = qp_o._osqp
        assert qp_o._osqp is built  # persistent problem, updated in place
        q = r_o.q_next


@pytest.mark.parametrize("solver", SOLVERS)
def test_one_shot_qpsolvers_path_matches_the_persistent_one(panda, solver):
    eff = panda.effector
    compound, q = _compound_at_a_binding_limit(panda)
    a = QPResolver(eff, solver=solver).step(compound, q)
    b = QPResolver(eff, solver=solver, persistent=False).step(compound, q)
    assert a.ok and b.ok and a.solved and b.solved
    assert np.allclose(a.dq, b.dq, atol=1e-9)


@pytest.mark.skipif("daqp" not in qpsolvers.available_solvers, reason="daqp not installed")
def test_persistent_daqp_reads_data_rewritten_in_place(panda):
    """The resolver rewrites P, c and the bounds in place and then hands daqp only the new H:
    every solve must still see the current c and bounds (checked against one-shot daqp)."""
    import daqp

    eff = panda.effector
    n = eff.size
    qp = QPResolver(eff, solver="daqp")
    rng = np.random.default_rng(2)
    active = 0
    for _ in range(200):
        A = rng.normal(size=(n + 2, n))
        np.dot(A.T, A, out=qp._P)
        qp._P_diag += 1e-3
        qp._c[:] = rng.normal(size=n) * 5
        qp._lo[:] = -rng.uniform(0.1, 2.0, n)
        qp._hi[:] = rng.uniform(0.1, 2.0, n)
        P, c, lo, hi = (a.copy() for a in (qp._P, qp._c, qp._lo, qp._hi))
        x, status = qp._solve_qp(qp._P, qp._c, qp._lo, qp._hi)
        ref, _, flag, _ = daqp.solve(P, c, np.zeros((0, n)), hi, lo, np.zeros(n, dtype=np.intc))
        assert status == "solved" and flag >= 1
        assert np.allclose(x, ref, atol=1e-9)
        active += int(np.any(np.isclose(x, lo) | np.isclose(x, hi)))
    assert active > 50  # the bounds mattered
