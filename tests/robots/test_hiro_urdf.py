"""Our HIRO URDF: hiro.md section 9 FK values, Pinocchio vs PyBullet FK agreement, frames."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pybullet as p
import pytest

from robots import hiro
from robots.transforms import matrix_to_rpy, quat_to_matrix


@pytest.fixture(scope="module")
def model():
    m = pin.buildModelFromUrdf(str(hiro.hiro_urdf_path()))
    return m, m.createData()


@pytest.fixture(scope="module")
def bullet():
    cid = p.connect(p.DIRECT)
    body = p.loadURDF(str(hiro.hiro_urdf_path()), useFixedBase=True, physicsClientId=cid)
    yield cid, body
    p.disconnect(cid)


def test_shipped_urdf_is_the_generated_one():
    for variant in hiro.RARM_J5_OFFSETS:
        assert hiro.hiro_urdf_path(variant).read_text() == hiro.hiro_urdf_text(variant)


def test_fifteen_dof_in_the_documented_order(model):
    m, _ = model
    assert m.nq == 15
    assert sorted(m.names[1:]) == sorted(hiro.JOINT_NAMES)
    for name in (hiro.R_WRIST_FT_FRAME, hiro.L_WRIST_FT_FRAME, hiro.R_TOOL_FRAME,
                 hiro.R_PART_FRAME):
        assert m.existFrame(name)


@pytest.mark.parametrize("q_rarm, l5, rpy, tcp", [
    (np.zeros(6), (-0.06860, -0.07923, -0.21822), (0.261799, 0, 0), (-0.11960, -0.07147, -0.23943)),
    (hiro.Q_INIT[3:9], (0.30229, -0.17554, 0.10942), (0.18053, -1.45468, -0.24871),
     (0.31901, -0.17358, 0.05624)),
])
def test_fk_matches_hiro_md_section_9(model, q_rarm, l5, rpy, tcp):
    m, d = model
    q = np.zeros(15)
    q[3:9] = q_rarm
    pin.framesForwardKinematics(m, d, hiro.pinocchio_configuration(m, q))
    M5 = d.oMf[m.getFrameId("RARM_LINK5")]
    assert np.allclose(M5.translation, l5, atol=1e-5)
    assert np.allclose(matrix_to_rpy(M5.rotation), rpy, atol=1e-5)
    assert np.allclose(d.oMf[m.getFrameId(hiro.R_TOOL_FRAME)].translation, tcp, atol=1e-5)
    assert np.allclose(d.oMf[m.getFrameId(hiro.R_WRIST_FT_FRAME)].translation, l5, atol=1e-5)


def test_ikfast_variant_matches_logged_tcp():
    m = pin.buildModelFromUrdf(str(hiro.hiro_urdf_path("ikfast")))
    d = m.createData()
    pin.framesForwardKinematics(m, d, hiro.pinocchio_configuration(m, hiro.Q_INIT))
    tcp = d.oMf[m.getFrameId(hiro.R_TOOL_FRAME)].translation + np.array([0, 0, 0.45])
    assert np.allclose(tcp, (0.310429, -0.173769, 0.537008), atol=2e-5)


def test_fk_agrees_with_pybullet_on_every_link_over_100_configs(model, bullet):
    m, d = model
    cid, body = bullet
    lo, hi, _ = hiro.joint_limits()
    rng = np.random.default_rng(7)
    index = {p.getJointInfo(body, j, physicsClientId=cid)[1].decode(): j
             for j in range(p.getNumJoints(body, physicsClientId=cid))}
    links = {p.getJointInfo(body, j, physicsClientId=cid)[12].decode(): j
             for j in range(p.getNumJoints(body, physicsClientId=cid))}
    assert len(links) == 20
    worst_p = worst_r = 0.0
    for _ in range(100):
        q = rng.uniform(lo, hi)
        for k, name in enumerate(hiro.JOINT_NAMES):
            p.resetJointState(body, index[name], q[k], physicsClientId=cid)
        pin.framesForwardKinematics(m, d, hiro.pinocchio_configuration(m, q))
        states = p.getLinkStates(body, list(links.values()), computeForwardKinematics=1,
                                 physicsClientId=cid)
        for (name, _j), st in zip(links.items(), states, strict=True):
            M = d.oMf[m.getFrameId(name)]
            worst_p = max(worst_p, float(np.abs(np.asarray(st[4]) - M.translation).max()))
            R = quat_to_matrix(st[5])
            worst_r = max(worst_r, float(np.linalg.norm(pin.log3(R.T @ M.rotation))))
    assert worst_p < 1e-6
    assert worst_r < 1e-6


def test_unknown_robot_name_is_a_clear_error():
    with pytest.raises(ValueError, match="robot: unknown robot name 'kuka'"):
        hiro.robot_urdf_path("kuka")
    with pytest.raises(ValueError, match="rarm_j5"):
        hiro.hiro_urdf_path("nextage")


def test_loads_through_controlbasis_robot_model():
    """The pivot engineer's path: controlbasis.RobotModel on our URDF, right arm only."""
    from controlbasis.model import RobotModel
    locked = {n: float(hiro.Q_INIT[k]) for k, n in enumerate(hiro.JOINT_NAMES)
              if n not in hiro.RARM_JOINT_NAMES}
    rm = RobotModel.from_urdf(hiro.hiro_urdf_path(), locked_joints=locked)
    assert rm.nq == 6 and set(rm.joint_names) == set(hiro.RARM_JOINT_NAMES)
    rm.update(rm.configuration(dict(zip(hiro.RARM_JOINT_NAMES, hiro.Q_INIT[3:9], strict=True))))
    assert np.allclose(rm.frame_position(hiro.R_TOOL_FRAME), (0.31901, -0.17358, 0.05624),
                       atol=1e-5)


@pytest.mark.parametrize("tilt_deg, q_expected", [
    (0.0, (0.0349, 0.0247, -1.9353, 0.2776, 0.3368, 0.0578)),
    (11.9, (0.0589, -0.0851, -1.9143, 0.3037, 0.6355, 0.0694)),
    (22.5, (0.0735, -0.1938, -1.8521, 0.3316, 0.8682, 0.0857)),
])
def test_tilted_approach_is_reachable_at_the_tray(tilt_deg, q_expected):
    """hiro.md 7.4: the TCP on the pivot point F + (23.64, -1.70, 0.35) mm with the part
    tilted (far edge down) is reachable with the right arm, chest fixed, as tabulated."""
    from robots.kinematics import HiroKinematics
    from robots.transforms import Pose, rot_y
    kin = HiroKinematics()
    target = Pose(rot_y(-np.pi / 2 + np.radians(tilt_deg)),
                  np.asarray(hiro.FEMALE_FRAME_IN_WAIST) + np.array([0.02364, -0.00170, 0.00035]))
    q = kin.ik(hiro.R_TOOL_FRAME, target, hiro.Q_INIT)
    assert np.allclose(q[3:9], q_expected, atol=2e-3)
    lo, hi, _ = hiro.joint_limits()
    assert np.all(q > lo + np.radians(30)) and np.all(q < hi - np.radians(30))
