"""RobotModel: loading, names, FK, Jacobian conventions, limits, locked joints, effectors."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from controlbasis import Convention, Effector, ModelLoadError, RobotModel, UnknownNameError
from controlbasis.model import example_robot_urdf


@pytest.mark.parametrize("name, nq", [("panda", 9), ("ur5", 6)])
def test_example_robot_data_models_load(name, nq):
    model = RobotModel.load(name)
    assert model.nq == nq
    urdf, package_dir = example_robot_urdf(name)
    assert urdf.is_file() and (package_dir / "example-robot-data").is_dir()
    # the same file through the path API gives the same model
    assert RobotModel.load(str(urdf)).joint_names == model.joint_names


def test_fk_matches_pinocchio(arm):
    rng = np.random.default_rng(1)
    q = arm.model.random_configuration(rng)
    arm.model.update(q)
    ref_data = arm.model.model.createData()
    pin.framesForwardKinematics(arm.model.model, ref_data, q)
    fid = arm.model.frame_id(arm.tip)
    assert np.allclose(arm.model.frame_pose(arm.tip).homogeneous, ref_data.oMf[fid].homogeneous)


def test_jacobian_conventions_agree_with_finite_differences(arm):
    rng = np.random.default_rng(2)
    model = arm.model
    q = model.random_configuration(rng, 0.8)
    model.update(q)
    T = model.frame_pose(arm.tip)
    J_lwa = model.frame_jacobian(arm.tip, Convention.LOCAL_WORLD_ALIGNED)
    J_loc = model.frame_jacobian(arm.tip, "local")
    J_w = model.frame_jacobian(arm.tip, Convention.WORLD)
    R = T.rotation
    assert np.allclose(J_lwa[:3], R @ J_loc[:3]) and np.allclose(J_lwa[3:], R @ J_loc[3:])
    assert np.allclose(J_w[3:], J_lwa[3:])
    # WORLD linear rows: velocity of the point at the world origin, v_o = v_p + p x w
    assert np.allclose(J_w[:3], J_lwa[:3] + np.cross(T.translation, J_lwa[3:].T).T)
    h = 1e-7
    for i in range(model.nv):
        dq = np.zeros(model.nv)
        dq[i] = h
        model.update(q + dq)
        p2 = model.frame_position(arm.tip)
        assert np.allclose((p2 - T.translation) / h, J_lwa[:3, i], atol=1e-5)
    model.update(q)


def test_limits_from_urdf():
    model = RobotModel.load("panda")
    assert model.position_lower[3] == pytest.approx(-3.0718)
    assert model.position_upper[5] == pytest.approx(3.7525)
    assert model.velocity_limit[0] == pytest.approx(2.175)


def test_locked_joints_and_named_configuration():
    full = RobotModel.load("panda")
    arm_only = RobotModel.load(
        "panda", locked_joints={"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}
    )
    assert arm_only.nq == 7 and "panda_finger_joint1" not in arm_only.joint_names
    q7 = np.array([0.1, -0.3, 0.2, -2.0, 0.1, 1.8, 0.5])
    fingers = {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}
    q9 = full.configuration(fingers, base=np.r_[q7, 0, 0])
    full.update(q9)
    arm_only.update(q7)
    left = "panda_leftfinger"
    assert np.allclose(full.frame_position(left), arm_only.frame_position(left))


def test_effector_subset_columns_and_apply():
    model = RobotModel.load("panda")
    eff = Effector(model, ["panda_joint2", "panda_joint4"])
    q = model.neutral()
    q[3] = -1.0
    model.update(q)
    J = model.frame_jacobian("panda_hand_tcp")
    assert np.array_equal(eff.columns(J), J[:, [1, 3]])
    q_next = eff.apply(q, [1.0, -2.0], 0.01)
    assert np.allclose(q_next - q, [0, 0.01, 0, -0.02, 0, 0, 0, 0, 0])
    assert eff.position_lower.tolist() == pytest.approx([-1.7628, -3.0718])


def test_missing_urdf_names_the_file(tmp_path):
    path = tmp_path / "nope.urdf"
    with pytest.raises(FileNotFoundError, match="nope.urdf"):
        RobotModel.from_urdf(path)


def test_invalid_urdf_names_the_file(tmp_path):
    path = tmp_path / "broken.urdf"
    path.write_text("<robot name='x'><link name='a'></robot")
    with pytest.raises(ModelLoadError, match="broken.urdf"):
        RobotModel.from_urdf(path)
    notrobot = tmp_path / "empty.urdf"
    notrobot.write_text("")
    with pytest.raises(ModelLoadError, match="empty.urdf"):
        RobotModel.from_urdf(notrobot)


def test_unknown_names_list_closest():
    model = RobotModel.load("panda")
    with pytest.raises(UnknownNameError, match="panda_hand_tcp") as err:
        model.frame_id("panda_hand_tpc")
    assert "closest names" in str(err.value)
    with pytest.raises(UnknownNameError, match="panda_joint1"):
        Effector(model, ["panda_joint_1"])
    with pytest.raises(UnknownNameError, match="ur5"):
        RobotModel.load("ur_5")


def test_wrong_q_size_names_the_field():
    model = RobotModel.load("ur5")
    with pytest.raises(ValueError, match="^q:"):
        model.update(np.zeros(5))
