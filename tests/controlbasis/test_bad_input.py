"""Bad input: clear errors naming the field/name; NaN sensors give state '-' and a zero command;
solver trouble comes back as a typed result, never as an exception in the loop."""

from __future__ import annotations

import numpy as np
import pytest

from controlbasis import (
    ControlCommand,
    Effector,
    QPResolver,
    State,
    StepStatus,
    UnknownNameError,
    WrenchSensor,
    force_controller,
    moment_controller,
    pose_controller,
    posture_controller,
    subject_to,
)


def test_unknown_frame_lists_closest_names(panda):
    with pytest.raises(UnknownNameError, match="closest names: panda_link7"):
        pose_controller(panda.effector, "panda_link_7")
    with pytest.raises(UnknownNameError, match="panda_hand"):
        WrenchSensor(panda.model, "panda_hnd", lambda: np.zeros(6))
    sensor = WrenchSensor(panda.model, "panda_link7", lambda: np.zeros(6))
    with pytest.raises(UnknownNameError, match="panda_link7"):
        force_controller(panda.effector, sensor, [1, 0, 0], reference_frame="panda_lnk7")


def test_unknown_joint_lists_closest_names(arm):
    with pytest.raises(UnknownNameError, match="closest names"):
        Effector(arm.model, [arm.effector.joint_names[0] + "x"])
    sensor = WrenchSensor(arm.model, arm.wrist, lambda: np.zeros(6))
    with pytest.raises(UnknownNameError, match=arm.shoulder_elbow[0]):
        force_controller(arm.effector, sensor, [1, 0, 0], joints=[arm.shoulder_elbow[0] + "_"])


@pytest.mark.parametrize(
    "build, field",
    [
        (lambda a, s: force_controller(a.effector, s, [1.0, 2.0]), "reference"),
        (lambda a, s: moment_controller(a.effector, s, [0, 1, 0], gain=[1, 2]), "gain"),
        (lambda a, s: posture_controller(a.effector, np.zeros(a.effector.size + 1)), "reference"),
        (lambda a, s: posture_controller(a.effector, None, stiffness=[1, 2]), "stiffness"),
        (lambda a, s: pose_controller(a.effector, a.tip, np.eye(3)), "reference"),
        (lambda a, s: force_controller(a.effector, s, [1, 0, 0], joints=[True, False]), "joints"),
        (lambda a, s: Effector(a.model, None, velocity_limit=[1.0]), "velocity_limit"),
        (lambda a, s: force_controller(a.effector, s, [np.nan, 0, 0]), "reference"),
    ],
)
def test_wrong_sizes_raise_value_error_naming_the_field(arm, build, field):
    sensor = WrenchSensor(arm.model, arm.wrist, lambda: np.zeros(6))
    with pytest.raises(ValueError, match=field):
        build(arm, sensor)


def test_wrong_q_and_wrench_source_sizes(arm):
    qp = QPResolver(arm.effector)
    ctrl = posture_controller(arm.effector, arm.effector.positions(arm.home))
    with pytest.raises(ValueError, match="^q:"):
        qp.step(ctrl, np.zeros(arm.model.nq + 1))
    sensor = WrenchSensor(arm.model, arm.wrist, lambda: np.zeros(5))
    force = force_controller(arm.effector, sensor, [1, 0, 0])
    with pytest.raises(ValueError, match="source"):
        qp.step(force, arm.home)


def test_nan_sensor_gives_undefined_state_and_zero_command(arm):
    reading = {"w": np.full(6, np.nan)}
    sensor = WrenchSensor(arm.model, arm.wrist, lambda: reading["w"])
    force = force_controller(arm.effector, sensor, [10, 0, 0], joints=arm.shoulder_elbow)
    moment = moment_controller(arm.effector, sensor, [0, 1, 0], joints=arm.wrist_joints)
    posture = posture_controller(arm.effector, arm.effector.positions(arm.home) + 0.1)
    qp = QPResolver(arm.effector)
    result = qp.step(force, arm.home)
    assert result.ok and result.state == "-"
    assert np.array_equal(result.dq, np.zeros(arm.effector.size))
    assert np.array_equal(result.q_next, arm.home)
    for mode in ("gradient", "task"):
        compound = subject_to(posture, subject_to(moment, force, mode=mode), mode=mode)
        result = qp.step(compound, arm.home)
        assert result.ok and result.state.startswith("--")
        assert np.all(np.isfinite(result.dq)) and np.all(np.isfinite(result.q_next))
        assert result.states[posture.name] is State.NOT_CONVERGED  # still works
    reading["w"] = np.array([1.0, 0, 0, np.inf, 0, 0])  # force defined, moment not
    result = qp.step(subject_to(moment, force), arm.home)
    assert result.state == "0-"
    assert np.all(np.isfinite(result.dq))


def test_no_reference_is_state_x(arm):
    result = QPResolver(arm.effector).step(pose_controller(arm.effector, arm.tip), arm.home)
    assert result.ok and result.state == "X" and not result.dq.any()


def test_unknown_solver_lists_installed():
    from controlbasis import Effector as _E
    from controlbasis import RobotModel

    eff = _E(RobotModel.load("ur5"))
    with pytest.raises(ValueError, match="solver: 'gurobi_fast' is not available; installed: "):
        QPResolver(eff, solver="gurobi_fast")


def test_solver_trouble_is_a_typed_result(arm, monkeypatch):
    eff = arm.effector
    qp = QPResolver(eff, skip_feasible=False, fallback=False)
    n = eff.size
    bad = ControlCommand(np.full(n, np.nan), "0", {}, np.zeros((0, n)), np.zeros((0, n)))
    result = qp.solve(bad, arm.home)
    assert not result.ok and result.status is StepStatus.INVALID_COMMAND
    assert np.array_equal(result.dq, np.zeros(n)) and result.reason
    inf_level = ControlCommand(np.zeros(n), "0", {}, np.zeros((0, n)), np.zeros((0, n)),
                               levels=[(np.full((1, n), np.inf), np.ones(1))])
    result = qp.solve(inf_level, arm.home)
    assert not result.ok and "objective" in result.reason

    def explode(*_):
        raise RuntimeError("solver crashed")

    monkeypatch.setattr(qp, "_solve_qp", explode)
    ctrl = posture_controller(eff, eff.positions(arm.home) + 0.2)
    result = qp.step(ctrl, arm.home)
    assert not result.ok and result.status is StepStatus.SOLVER_FAILED
    assert "solver crashed" in result.reason and not result.dq.any()
    monkeypatch.setattr(qp, "_solve_qp", lambda *a: (None, "primal infeasible"))
    result = qp.step(ctrl, arm.home)
    assert result.status is StepStatus.INFEASIBLE and "infeasible" in result.reason


def test_nan_joint_positions_give_a_typed_result_and_no_nan(arm):
    eff = arm.effector
    qp = QPResolver(eff)
    pose = pose_controller(eff, arm.tip, None)
    arm.model.update(arm.home)
    pose.reference = arm.model.frame_pose(arm.tip)
    good = qp.step(pose, arm.home)
    assert good.ok
    q_bad = arm.home.copy()
    q_bad[1] = np.nan
    result = qp.step(pose, q_bad)
    assert not result.ok and result.status is StepStatus.INVALID_INPUT
    assert eff.joint_names[1] in result.reason
    assert result.state == "-"
    assert not result.dq.any() and np.all(np.isfinite(result.q_next))
    assert np.array_equal(result.q_next, good.q_next)


def test_resolver_rejects_a_controller_of_another_effector(panda):
    other = Effector(panda.model, ["panda_joint1", "panda_joint2"], name="shoulder")
    ctrl = posture_controller(other, [0.0, 0.0])
    with pytest.raises(ValueError, match="shoulder"):
        QPResolver(panda.effector).step(ctrl, panda.home)
