"""Force and moment controllers against a linear spring environment (Must show): converge to
the reference within 2%, alone and as the compound force-dominant / moment-subordinate."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from controlbasis import QPResolver, WrenchSensor, force_controller, moment_controller, subject_to

K_LIN = 2000.0  # N/m
K_ROT = 20.0  # N*m/rad
F_REF = np.array([10.0, 0.0, 0.25])  # the paper's f_ref, N
M_REF = np.array([0.0, 2.0, 0.0])  # N*m


class SpringEnvironment:
    """Wrench of a linear spring on the sensor frame, anchored at its initial pose."""

    def __init__(self, model, frame, expressed_in):
        self.model, self.frame, self.expressed_in = model, frame, expressed_in
        self.T0 = model.frame_pose(frame)

    def wrench(self):
        T = self.model.frame_pose(self.frame)
        f = -K_LIN * (T.translation - self.T0.translation)
        m = -K_ROT * pin.log3(T.rotation @ self.T0.rotation.T)
        if self.expressed_in == "sensor":
            return np.r_[T.rotation.T @ f, T.rotation.T @ m]
        return np.r_[f, m]


def _run(arm, controller, sensor, steps=2000):
    qp = QPResolver(arm.effector, dt=0.005)
    q = arm.home.copy()
    for _ in range(steps):
        result = qp.step(controller, q)
        assert result.ok, result.reason
        q = result.q_next
    arm.model.update(q)
    return q, result


def _setup(arm, expressed_in):
    arm.model.update(arm.home)
    env = SpringEnvironment(arm.model, arm.wrist, expressed_in)
    sensor = WrenchSensor(arm.model, arm.wrist, env.wrench, expressed_in=expressed_in)
    return env, sensor


def _rel(value, ref):
    return np.linalg.norm(value - ref) / np.linalg.norm(ref)


@pytest.mark.parametrize("expressed_in", ["sensor", "world"])
def test_force_controller_converges_on_shoulder_elbow_joints(arm, expressed_in):
    env, sensor = _setup(arm, expressed_in)
    force = force_controller(arm.effector, sensor, F_REF, gain=0.05, joints=arm.shoulder_elbow)
    q, result = _run(arm, force, sensor)
    assert _rel(sensor.wrench(arm.wrist)[:3], F_REF) <= 0.02  # reference is in the sensor frame
    moved = q - arm.home
    wrist_idx = [arm.effector.index(j) for j in arm.wrist_joints]
    assert np.all(moved[wrist_idx] == 0.0)  # the mask: wrist joints untouched
    assert result.state == "1"


def test_moment_controller_converges_on_wrist_joints(arm):
    env, sensor = _setup(arm, "world")
    moment = moment_controller(arm.effector, sensor, M_REF, gain=0.05, reference_frame="world",
                               joints=arm.wrist_joints)
    q, _ = _run(arm, moment, sensor)
    assert _rel(sensor.wrench_world()[3:], M_REF) <= 0.02
    arm_idx = [arm.effector.index(j) for j in arm.shoulder_elbow]
    assert np.all((q - arm.home)[arm_idx] == 0.0)


@pytest.mark.parametrize("mode", ["gradient", "task"])
def test_compound_force_dominant_moment_subordinate_converges_in_both(arm, mode):
    env, sensor = _setup(arm, "sensor")
    force = force_controller(arm.effector, sensor, F_REF, gain=0.05, joints=arm.shoulder_elbow)
    moment = moment_controller(arm.effector, sensor, M_REF, gain=0.05, joints=arm.wrist_joints)
    compound = subject_to(moment, force, mode=mode)
    q, result = _run(arm, compound, sensor, steps=3000)
    w = sensor.wrench(arm.wrist)  # references are in the sensor frame
    assert _rel(w[:3], F_REF) <= 0.02
    assert _rel(w[3:], M_REF) <= 0.02
    assert result.state == "11"


def test_disjoint_masks_make_subject_to_a_superposition(arm):
    """pivot.md §3: force on shoulder/elbow, moment on the wrist -> u^T dq_M = 0, N dq_M = dq_M."""
    env, sensor = _setup(arm, "sensor")
    arm.model.update(arm.home)
    q = arm.home.copy()
    q[: arm.effector.size] += 0.01  # off the spring's rest pose: both errors non-zero
    force = force_controller(arm.effector, sensor, F_REF, gain=0.05, joints=arm.shoulder_elbow)
    moment = moment_controller(arm.effector, sensor, M_REF, gain=0.05, joints=arm.wrist_joints)
    for mode in ("gradient", "task"):
        arm.model.update(q)
        dq = subject_to(moment, force, mode=mode).evaluate().dq
        expected = force.evaluate().dq + moment.evaluate().dq
        assert np.allclose(dq, expected, rtol=0, atol=1e-15)


def test_original_gain_units(arm):
    """gain=0.01 rad/(s*N*m) at dt=5 ms is the original's 5e-5 rad/(N*m) per cycle."""
    env, sensor = _setup(arm, "sensor")
    q = arm.home.copy()
    q[: arm.effector.size] += 0.01
    arm.model.update(q)
    force = force_controller(arm.effector, sensor, F_REF, gain=0.01, joints=arm.shoulder_elbow)
    J = arm.model.frame_jacobian(arm.wrist)[:3, arm.effector.v_indices]
    R = arm.model.frame_rotation(arm.wrist)
    f_world = sensor.wrench_world()[:3]
    mask = arm.effector.mask(arm.shoulder_elbow)
    expected = 5e-5 * (J.T @ (f_world - R @ F_REF)) * mask  # Delta q per 5 ms cycle
    result = QPResolver(arm.effector, dt=0.005).step(force, q)
    assert np.allclose(result.delta_q, expected, rtol=1e-12, atol=1e-15)
