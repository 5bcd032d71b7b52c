"""Potentials: value = 1/2 e^T K e, gradient = K e, and Jacobians d e / d q (finite differences)."""

from __future__ import annotations

import numpy as np
import pytest

from controlbasis import (
    FrameSensor,
    JointLimitBarrier,
    JointPositionSensor,
    OrientationPotential,
    PosePotential,
    PositionPotential,
    PosturePotential,
    WrenchSensor,
)
from controlbasis.potentials import ForcePotential, MomentPotential


def _fd_jacobian(model, q, f, h=1e-7):
    model.update(q)
    e0 = f()
    cols = []
    for i in range(model.nv):
        dq = np.zeros(model.nv)
        dq[i] = h
        model.update(q + dq)
        cols.append((f() - e0) / h)
    model.update(q)
    return np.array(cols).T


@pytest.mark.parametrize("potential_cls", [PositionPotential, OrientationPotential, PosePotential])
def test_frame_potentials_value_gradient_and_jacobian(arm, potential_cls):
    model = arm.model
    rng = np.random.default_rng(3)
    q = model.random_configuration(rng, 0.6)
    model.update(model.random_configuration(rng, 0.6))
    T_ref = model.frame_pose(arm.tip)
    potential = potential_cls(stiffness=np.arange(1.0, potential_cls.dimension + 1))
    sensor = FrameSensor(model, arm.tip)
    potential.bind(sensor, arm.effector)
    ref = {PositionPotential: T_ref.translation, OrientationPotential: T_ref.rotation,
           PosePotential: T_ref}[potential_cls]
    ref = potential.check_reference(ref)
    model.update(q)
    m = potential.measure(sensor)
    pv, J = potential.evaluate_with_jacobian(sensor, m, ref)
    K = potential.stiffness
    assert pv.value == pytest.approx(0.5 * pv.error @ (K * pv.error))
    assert np.allclose(pv.gradient, K * pv.error)
    assert pv.value > 0
    J_fd = _fd_jacobian(model, q, lambda: potential.error(potential.measure(sensor), ref))
    assert np.allclose(J, J_fd, atol=1e-5)
    # zero at the reference
    model.update(q)
    assert potential.evaluate(potential.measure(sensor), potential.check_reference(
        {PositionPotential: m, OrientationPotential: m, PosePotential: m}[potential_cls]
    )).value == pytest.approx(0.0, abs=1e-20)


def test_wrench_potentials_split_force_and_moment(panda):
    model = panda.model
    model.update(panda.home)
    w = np.array([1.0, -2.0, 3.0, 0.1, 0.2, -0.3])
    sensor = WrenchSensor(model, panda.wrist, lambda: w, expressed_in="sensor")
    R = model.frame_rotation(panda.wrist)
    for cls, part in ((ForcePotential, slice(0, 3)), (MomentPotential, slice(3, 6))):
        potential = cls(stiffness=2.0)
        potential.bind(sensor, panda.effector)
        ref = potential.check_reference([0.5, 0.5, 0.5])
        m = potential.measure(sensor)
        assert np.allclose(m, R @ w[part])  # world axes
        pv = potential.evaluate(m, ref)
        assert np.allclose(pv.error, R @ w[part] - ref)
        assert pv.value == pytest.approx(pv.error @ pv.error)  # 1/2 * 2 * |e|^2
        # sensitivity of a reaction wrench to motion is -J (the stiffness lives in the gain)
        J = potential.jacobian(sensor, m, ref)
        assert np.allclose(J, -model.frame_jacobian(panda.wrist)[part])


def test_posture_and_joint_limit_barrier(panda):
    eff = panda.effector
    sensor = JointPositionSensor(eff)
    posture = PosturePotential(stiffness=3.0)
    posture.bind(sensor, eff)
    q = panda.home.copy()
    panda.model.update(q)
    ref = posture.check_reference(eff.positions(q) + 0.1)
    pv = posture.evaluate(posture.measure(sensor), ref)
    assert np.allclose(pv.error, -0.1) and np.allclose(pv.gradient, -0.3)
    assert pv.value == pytest.approx(0.5 * 3.0 * 7 * 0.01)
    barrier = JointLimitBarrier(stiffness=1.0, margin=0.2)
    barrier.bind(sensor, eff)
    q[0] = eff.position_upper[0] - 0.05  # 0.15 inside the margin band
    q[1] = eff.position_lower[1] + 0.1  # 0.1 inside the band at the lower end
    panda.model.update(q)
    e = barrier.evaluate(barrier.measure(sensor), None).error
    assert e[0] == pytest.approx(0.15) and e[1] == pytest.approx(-0.1)
    assert np.all(e[2:] == 0.0)
    J = barrier.jacobian(sensor, None, None)
    assert np.array_equal(J[:, eff.v_indices], np.eye(7))


@pytest.mark.parametrize("stiffness", [1.0, [1.0, 2.0, 3.0, 0.5, 0.5, 4.0]])
def test_evaluate_sensor_matches_the_step_by_step_evaluation(arm, stiffness):
    """The fused per-cycle `evaluate_sensor` gives exactly what measure + evaluate_with_jacobian
    give (pose, posture, barrier, with and without K = I), and None on a NaN configuration."""
    model, eff = arm.model, arm.effector
    rng = np.random.default_rng(8)
    frame, joints = FrameSensor(model, arm.tip), JointPositionSensor(eff)
    pose = PosePotential(stiffness)
    pose.bind(frame, eff)
    posture = PosturePotential(2.5 if isinstance(stiffness, list) else stiffness)
    posture.bind(joints, eff)
    barrier = JointLimitBarrier(margin=0.3)
    barrier.bind(joints, eff)
    model.update(model.random_configuration(rng, 0.6))
    pose_ref = pose.check_reference(model.frame_pose(arm.tip))
    posture_ref = posture.check_reference(eff.positions(model.q))
    for _ in range(5):
        model.update(model.random_configuration(rng, 0.9))
        for potential, sensor, ref in ((pose, frame, pose_ref), (posture, joints, posture_ref),
                                       (barrier, joints, None)):
            value, e, g, J = potential.evaluate_sensor(sensor, ref)
            pv, J2 = potential.evaluate_with_jacobian(sensor, potential.measure(sensor), ref)
            assert value == pv.value
            assert np.array_equal(e, pv.error) and np.array_equal(g, pv.gradient)
            assert np.array_equal(J, J2)
            assert np.allclose(g, potential.stiffness * e)
    q = model.q.copy()
    q[0] = np.nan
    model.update(q)
    assert pose.evaluate_sensor(frame, pose_ref) is None
    assert posture.evaluate_sensor(joints, posture_ref) is None


def test_stiffness_can_be_reassigned(panda):
    eff = panda.effector
    sensor = JointPositionSensor(eff)
    posture = PosturePotential()
    posture.bind(sensor, eff)
    panda.model.update(panda.home)
    ref = posture.check_reference(eff.positions(panda.home) + 0.1)
    posture.stiffness = 2.0
    _, e, g, _ = posture.evaluate_sensor(sensor, ref)
    assert np.allclose(g, 2.0 * e)
    with pytest.raises(ValueError, match="stiffness"):
        posture.stiffness = -1.0
