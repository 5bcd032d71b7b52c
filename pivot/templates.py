"""Controller templates of the Pivot Approach, built from ``controlbasis`` controllers.

* :class:`TrackingTemplate` — Φ_APR: a guarded approach, the TCP pose tracked along a moving
  target (waypoints) by a pose controller (position + orientation, damped pseudo-inverse).
* :class:`ForceMomentTemplate` — π_ROT / π_CI: a force controller (Jacobian transpose on the
  shoulder/elbow joints q0-q2) and a moment controller (Jacobian transpose on the wrist joints
  q3-q5), references in the sensor frame S, composed dominant ▷ subordinate with
  ``subject_to(..., mode="gradient")`` (the original's rank-1 projector, pivot.md §3).
* :class:`HoldTemplate` — π_MAT: no controller, the joint command stays (pivot.md §1.2).

A template's :meth:`command` returns a ``controlbasis`` ``ControlCommand`` (effector joint
velocities, rad/s) at the model's current kinematics; the trial runner resolves it through
the QP under joint limits and integrates it onto the commanded angles.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from controlbasis.composition import subject_to
from controlbasis.controller import ControlCommand, Controller, State
from controlbasis.effector import Effector
from controlbasis.model import RobotModel
from controlbasis.potentials import ForcePotential, MomentPotential, PosePotential
from controlbasis.sensors import FrameSensor, WrenchSensor
from pivot.profiles import StateGains
from pivot.waypoints import cosine_blend


@dataclass
class Rig:
    """The robot-side resources the templates use (one per trial).

    ``wrench`` reads the *filtered* wrench of the trial's sensing pipeline in the sensor frame
    ``sensor_frame`` (environment on robot). ``tcp`` is the tool frame tracked in Approach.
    ``force_joints`` / ``moment_joints`` are the joint masks of the original split.
    """

    model: RobotModel
    arm: Effector
    wrench: WrenchSensor
    tcp: FrameSensor
    sensor_frame: str
    force_joints: Sequence[str]
    moment_joints: Sequence[str]
    dt: float = 0.005


class Template:
    """Base of a controller template: ``enter`` on state entry, ``command`` every cycle."""

    def enter(self, t: float) -> None:
        """Called when the owning state is entered (controller time ``t``, s)."""

    def command(self, t: float) -> ControlCommand:  # pragma: no cover - abstract
        raise NotImplementedError


def _zero_command(n: int, name: str) -> ControlCommand:
    return ControlCommand(
        dq=np.zeros(n),
        state=State.NO_REFERENCE.value,
        states={},
        task_rows=np.zeros((0, n)),
        update_rows=np.zeros((0, n)),
        levels=[],
    )


class HoldTemplate(Template):
    """π_MAT (and Abort): no controller; the commanded joint angles stay where they are."""

    def __init__(self, rig: Rig):
        self.rig = rig

    def command(self, t: float) -> ControlCommand:
        return _zero_command(self.rig.arm.size, "hold")


TargetFn = Callable[[float], tuple[np.ndarray, np.ndarray]]  # t -> (p_tcp_W m, R_W_tcp)


class TrackingTemplate(Template):
    """Φ_APR: the TCP pose follows ``target(t)`` (position m and rotation in W).

    ``gain_per_cycle`` is the fraction of the pose error removed per control cycle (the
    original solved IK to convergence every cycle, i.e. 1.0; a little less keeps the
    damped pseudo-inverse smooth near singular postures).
    """

    def __init__(self, rig: Rig, target: TargetFn, gain_per_cycle: float = 0.8,
                 damping: float = 1e-3):
        self.rig = rig
        self.target = target
        self.controller = Controller(
            PosePotential(),
            rig.tcp,
            rig.arm,
            reference=None,
            gain=gain_per_cycle / rig.dt,
            mapping="pinv",
            damping=damping,
            name="pose@tcp",
        )

    def command(self, t: float) -> ControlCommand:
        p, R = self.target(t)
        self.controller.reference = pin.SE3(np.asarray(R, float), np.asarray(p, float))
        return self.controller.evaluate(self.rig.dt)


class ForceMomentTemplate(Template):
    """π_ROT / π_CI: force and moment controllers in S, dominant ▷ subordinate.

    Gains come in the original's units, rad/(N m) per 5 ms cycle (pivot.md §2.5), and are
    converted to the controllers' 1/s gains by dividing by the period.
    """

    def __init__(self, rig: Rig, gains: StateGains, mode: str = "gradient"):
        self.rig = rig
        self.gains = gains
        dt = rig.dt
        self.force = Controller(
            ForcePotential(),
            rig.wrench,
            rig.arm,
            reference=np.asarray(gains.f_ref_S_N, float),
            gain=np.asarray(gains.force_axes_W, float) * (gains.k_force / dt),
            mapping="transpose",
            joints=list(rig.force_joints),
            reference_frame=rig.sensor_frame,
            tol_value=0.5,
            name="force@S",
        )
        self.moment = Controller(
            MomentPotential(),
            rig.wrench,
            rig.arm,
            reference=np.asarray(gains.m_ref_S_Nm, float),
            gain=np.asarray(gains.moment_axes_W, float) * (gains.k_moment / dt),
            mapping="transpose",
            joints=list(rig.moment_joints),
            reference_frame=rig.sensor_frame,
            tol_value=0.05,
            name="moment@S",
        )
        if gains.dominant == "force":
            self.compound = subject_to(self.moment, self.force, mode=mode)
        elif gains.dominant == "moment":
            self.compound = subject_to(self.force, self.moment, mode=mode)
        else:
            raise ValueError(f"dominant: must be 'force' or 'moment', got {gains.dominant!r}")

    def command(self, t: float) -> ControlCommand:
        return self.compound.evaluate(self.rig.dt)


class HybridInsertionTemplate(Template):
    """π_CI as a hybrid controller: the TCP is held on ``target(t)`` in x, y and orientation
    by a pose controller (damped pseudo-inverse), and pushed along the world vertical by the
    force controller (Jacobian transpose on q0-q2, reference in S), the force subject to
    the pose in ``gradient`` mode. The pose reference takes the *measured* TCP height every
    cycle, so the pose controller never fights the force controller along z.
    """

    def __init__(self, rig: Rig, target: TargetFn, gains: StateGains,
                 pose_gain_per_cycle: float = 0.05, mode: str = "gradient",
                 rotation_rate_rad_s: float = 0.042, force_mapping: str = "pinv",
                 force_gain_m_per_N_s: float | None = 1e-3):
        self.rig = rig
        self.target = target
        self.gains = gains
        self.rotation_rate = float(rotation_rate_rad_s)
        self._t0: float | None = None
        self._R0: np.ndarray | None = None
        dt = rig.dt
        self.pose = Controller(
            PosePotential(), rig.tcp, rig.arm, reference=None,
            gain=pose_gain_per_cycle / dt, mapping="pinv", damping=1e-3, name="pose@tcp",
        )
        self.force = Controller(
            ForcePotential(), rig.wrench, rig.arm,
            reference=np.asarray(gains.f_ref_S_N, float),
            gain=np.asarray(gains.force_axes_W, float) * (
                gains.k_force / dt if force_gain_m_per_N_s is None else force_gain_m_per_N_s),
            mapping=force_mapping, joints=list(rig.force_joints),
            reference_frame=rig.sensor_frame, tol_value=0.5, name="force@S",
        )
        self.compound = subject_to(self.force, self.pose, mode=mode)

    def enter(self, t: float) -> None:
        # The attitude goes from where the state finds it to the target's at a fixed rate
        # (the pivot about the TCP), instead of jumping there.
        self._t0 = t
        self._R0 = self.rig.tcp.rotation().copy()

    def command(self, t: float) -> ControlCommand:
        p, R = self.target(t)
        if self._R0 is None:
            self.enter(t)
        w = pin.log3(self._R0.T @ np.asarray(R, float))
        angle = float(np.linalg.norm(w))
        s = 1.0 if angle < 1e-9 else min(1.0, self.rotation_rate * (t - self._t0) / angle)
        R_ref = self._R0 @ pin.exp3(s * w)
        p_ref = np.array([p[0], p[1], self.rig.tcp.position()[2]])
        self.pose.reference = pin.SE3(R_ref, p_ref)
        return self.compound.evaluate(self.rig.dt)


class GuardedPushTemplate(TrackingTemplate):
    """π_CI's final push as a guarded move: the TCP keeps the target's x, y and attitude and
    descends from where the state finds it at ``speed_m_s`` down to ``depth_m`` below the
    target height; the wrist compliance turns the commanded overtravel into the insertion
    force, and the automaton stops the push on the snap event (the original's code-2012
    push also ended on a wrist height, pivot.md §5.4)."""

    def __init__(self, rig: Rig, target: TargetFn, speed_m_s: float = 0.01,
                 depth_m: float = 0.004, gain_per_cycle: float = 0.8):
        self._xy_target = target
        self.speed = float(speed_m_s)
        self.depth = float(depth_m)
        self._t0: float | None = None
        self._z0 = 0.0
        super().__init__(rig, self._push_target, gain_per_cycle=gain_per_cycle)

    def enter(self, t: float) -> None:
        self._t0 = t
        self._z0 = float(self.rig.tcp.position()[2])

    def _push_target(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        if self._t0 is None:
            self.enter(t)
        p, R = self._xy_target(t)
        z = max(self._z0 - self.speed * (t - self._t0), float(p[2]) - self.depth)
        return np.array([p[0], p[1], z]), R


class EntryPoseOffsetTemplate(TrackingTemplate):
    """A TCP target offset from the pose where the state finds it (position in W, m),
    attitude held; a subclass gives the offset as a function of time, :meth:`offset_W`."""

    def __init__(self, rig: Rig, gain_per_cycle: float = 0.8):
        self._t0: float | None = None
        self._p0 = np.zeros(3)
        self._R0 = np.eye(3)
        super().__init__(rig, self._offset_target, gain_per_cycle=gain_per_cycle)

    def enter(self, t: float) -> None:
        self._t0 = t
        self._p0 = self.rig.tcp.position().copy()
        self._R0 = self.rig.tcp.rotation().copy()

    def offset_W(self, t: float) -> np.ndarray:
        """The target's offset from the entry position at time ``t`` (W, m)."""
        raise NotImplementedError

    def _offset_target(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        if self._t0 is None:
            self.enter(t)
        return self._p0 + self.offset_W(t), self._R0


class PullTestTemplate(EntryPoseOffsetTemplate):
    """π_MAT with a retention check: from the pose where the state finds it, the TCP rises
    ``lift_m`` along W's z and comes back (cosine profile up over the first half of
    ``duration_s``, down over the second), attitude held, then holds that pose.

    The lift first relaxes the wrist spring's seated push and then pulls: a cover whose hooks
    engaged catches on the catch ledges and the wrist reads the pull (~ -12 N on Fz_W with
    2.5 mm on our cell); a cover that is not engaged (resting on the rim, hooks on their
    lands) rises with the hand and the wrist reads its weight only. On the way back the
    push returns, so a snapped cover ends seated as before."""

    def __init__(self, rig: Rig, lift_m: float = 0.0025, duration_s: float = 0.6,
                 gain_per_cycle: float = 0.8):
        if not (math.isfinite(lift_m) and lift_m >= 0):
            raise ValueError(f"lift_m: must be a finite length >= 0 (m), got {lift_m}")
        if not (math.isfinite(duration_s) and duration_s > 0):
            raise ValueError(f"duration_s: must be > 0 (s), got {duration_s}")
        self.lift = float(lift_m)
        self.duration = float(duration_s)
        super().__init__(rig, gain_per_cycle)

    def lift_at(self, t: float) -> float:
        """Height of the TCP target above the entry pose at time ``t`` (m)."""
        u = (t - self._t0) / self.duration if self._t0 is not None else 0.0
        return self.lift * cosine_blend(2.0 * u if u < 0.5 else 2.0 - 2.0 * u)

    def offset_W(self, t: float) -> np.ndarray:
        return np.array([0.0, 0.0, self.lift_at(t)])


class RetreatTemplate(EntryPoseOffsetTemplate):
    """Recover's back-off: from the pose where the state finds it, the TCP moves
    ``distance_m`` along ``direction_W`` (unit vector in W) over ``duration_s`` with the
    waypoints' cosine profile, attitude held, under the pose controller (the automaton's
    guards, the wrench limit among them, stay active)."""

    def __init__(self, rig: Rig, direction_W: np.ndarray, distance_m: float = 0.02,
                 duration_s: float = 1.0, gain_per_cycle: float = 0.8):
        u = np.asarray(direction_W, float).reshape(3)
        n = float(np.linalg.norm(u))
        if not n > 0:
            raise ValueError(f"direction_W: must be a non-zero vector, got {u.tolist()}")
        if not (distance_m >= 0 and duration_s > 0):
            raise ValueError(f"distance_m >= 0 and duration_s > 0 needed, got {distance_m}, "
                             f"{duration_s}")
        self.direction_W = u / n
        self.returning = False
        self.distance = float(distance_m)
        self.duration = float(duration_s)
        super().__init__(rig, gain_per_cycle)

    def enter(self, t: float) -> None:
        super().enter(t)
        self.returning = False

    def return_to_start(self) -> None:
        """Stop backing off: the target goes back to the pose where the state was entered."""
        self.returning = True

    def offset_W(self, t: float) -> np.ndarray:
        if self.returning:
            return np.zeros(3)
        s = cosine_blend((t - self._t0) / self.duration)
        return s * self.distance * self.direction_W
