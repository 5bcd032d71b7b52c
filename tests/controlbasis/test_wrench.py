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
