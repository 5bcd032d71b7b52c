"""Ready-made primitive controllers: the usual potential + sensor pairings in one call."""

from __future__ import annotations

from collections.abc import Callable, Sequence

from numpy.typing import ArrayLike

from controlbasis.controller import Controller
from controlbasis.effector import Effector
from controlbasis.potentials import (
    ForcePotential,
    JointLimitBarrier,
    MomentPotential,
    OrientationPotential,
    PosePotential,
    PositionPotential,
    PosturePotential,
)
from controlbasis.sensors import WORLD, FrameSensor, JointPositionSensor, WrenchSensor

__all__ = [
    "pose_controller",
    "position_controller",
    "orientation_controller",
    "force_controller",
    "moment_controller",
    "posture_controller",
    "joint_limit_controller",
    "wrench_sensor",
]


def pose_controller(
    effector: Effector,
    frame: str,
    target=None,
    gain: ArrayLike = 20.0,
    *,
    stiffness: ArrayLike = 1.0,
    reference_frame: str = WORLD,
    joints: Sequence[str] | None = None,
    name: str | None = None,
    **kwargs,
) -> Controller:
    """Drive `frame` to `target` (pinocchio.SE3 or 4x4, in `reference_frame`, default world).

    Damped pseudo-inverse mapping; error = [p - p_ref (m, world); log3(R_ref^T R) (rad)],
    decaying at `gain` 1/s (20/s: a 0.05 s time constant, velocity limits permitting).
    """
    return Controller(
        PosePotential(stiffness), FrameSensor(effector.model, frame), effector, target, gain,
        mapping="pinv", joints=joints, reference_frame=reference_frame,
        name=name or f"pose@{frame}", **kwargs,
    )


def position_controller(effector, frame, target=None, gain=20.0, *, stiffness=1.0,
                        reference_frame=WORLD, joints=None, name=None, **kwargs) -> Controller:
    """Drive the origin of `frame` to `target` (m, in `reference_frame`)."""
    return Controller(
        PositionPotential(stiffness), FrameSensor(effector.model, frame), effector, target, gain,
        mapping="pinv", joints=joints, reference_frame=reference_frame,
        name=name or f"position@{frame}", **kwargs,
    )


def orientation_controller(effector, frame, target=None, gain=20.0, *, stiffness=1.0,
                           reference_frame=WORLD, joints=None, name=None, **kwargs) -> Controller:
    """Drive the attitude of `frame` to the rotation matrix `target` (in `reference_frame`)."""
    return Controller(
        OrientationPotential(stiffness), FrameSensor(effector.model, frame), effector, target,
        gain, mapping="pinv", joints=joints, reference_frame=reference_frame,
        name=name or f"orientation@{frame}", **kwargs,
    )


def wrench_sensor(
    effector_or_model, frame: str, source: Callable[[], ArrayLike], **kwargs
) -> WrenchSensor:
    """A `WrenchSensor` on `frame` fed by `source` (e.g. ``lambda: world.wrench()``)."""
    model = getattr(effector_or_model, "model", effector_or_model)
    return WrenchSensor(model, frame, source, **kwargs)


def force_controller(
    effector: Effector,
    sensor: WrenchSensor,
    f_ref_N: ArrayLike | None = None,
    gain: ArrayLike = 0.01,
    *,
    reference_frame: str | None = None,
    joints: Sequence[str] | None = None,
    stiffness: ArrayLike = 1.0,
    mapping: str = "transpose",
    name: str | None = None,
    **kwargs,
) -> Controller:
    """Regulate the sensed force to `f_ref_N` (N) by J^T, on `joints` only (e.g. shoulder/elbow).

    `reference_frame` defaults to the sensor frame (the original wrote f_ref in the wrist
    sensor frame); pass "world" for world axes. gain in rad/(s*N*m): the original's
    5e-5 rad/(N*m) per 5 ms cycle is 0.01.
    """
    return Controller(
        ForcePotential(stiffness), sensor, effector, f_ref_N, gain, mapping=mapping, joints=joints,
        reference_frame=sensor.frame if reference_frame is None else reference_frame,
        name=name or f"force@{sensor.frame}", **kwargs,
    )


def moment_controller(
    effector: Effector,
    sensor: WrenchSensor,
    m_ref_Nm: ArrayLike | None = None,
    gain: ArrayLike = 7e-4,
    *,
    reference_frame: str | None = None,
    joints: Sequence[str] | None = None,
    stiffness: ArrayLike = 1.0,
    mapping: str = "transpose",
    name: str | None = None,
    **kwargs,
) -> Controller:
    """Regulate the sensed moment to `m_ref_Nm` (N*m) by J^T, on `joints` only (e.g. the wrist).

    gain in rad/(s*N*m): the original's effective 3.5e-6 per 5 ms cycle is 7e-4.
    """
    return Controller(
        MomentPotential(stiffness), sensor, effector, m_ref_Nm, gain, mapping=mapping,
        joints=joints, reference_frame=sensor.frame if reference_frame is None else reference_frame,
        name=name or f"moment@{sensor.frame}", **kwargs,
    )


def posture_controller(effector: Effector, q_ref=None, gain: ArrayLike = 1.0, *,
                       stiffness: ArrayLike = 1.0, joints=None, name=None, **kwargs) -> Controller:
    """Pull the effector joints to `q_ref` (rad, over `effector.joint_names`)."""
    return Controller(
        PosturePotential(stiffness), JointPositionSensor(effector), effector, q_ref, gain,
        mapping="transpose", joints=joints, name=name or f"posture@{effector.name}", **kwargs,
    )


def joint_limit_controller(effector: Effector, margin: float = 0.1, gain: ArrayLike = 5.0, *,
                           stiffness: ArrayLike = 1.0, name=None, **kwargs) -> Controller:
    """Push joints out of the `margin` band (rad) next to their limits (soft barrier)."""
    return Controller(
        JointLimitBarrier(stiffness, margin), JointPositionSensor(effector), effector, None, gain,
        mapping="transpose", name=name or f"limits@{effector.name}", **kwargs,
    )


