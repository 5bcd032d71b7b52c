"""The Pivot Approach (paper §III, Fig. 3) declared with the generic automaton.

    Approach  (Φ_APR: tilted guarded approach along the waypoints, pose tracking via the QP)
        -> Rotation   when t > 0.8 t_last_waypoint and Fx_S > 9 N
    Rotation  (π_ROT = moment ◁ force: f_ref {10, 0, 0.25} N, m_ref {0, 20, 0} N m in S;
               the moment reference acts as a pivot-rate command, pivot.md §2.5)
        -> Snap       when My_S > 0.60 N m   (code-2016: t > 4.5 s and q4 < 0.4455)
    Snap      (π_CI, logged as Snap; two sub-states like code-2016's Insertion/SubInsertion)
        Insertion     the cover pivots flat about the TCP (the pivot edge) at the Rotation's
                      rate while the force controller keeps pressing (10 N)
        -> SubInsertion (not logged)  when the part is flat (pitch_W < -1.567)
        SubInsertion  compliant push (25 N along the vertical, x, y and attitude held)
        -> Mating     on the snap event: the filtered Fz_W falls faster than 1000 N/s (the
                      paper's snap impulse), or the push holds its force for 1 s (seated)
    Mating    (π_MAT: hold, no controller; profile ``paper-pull-test``: a retention check,
               the TCP rises 2.5 mm and returns within 0.6 s, see PullTestTemplate)
        -> End        after the settle time (1.0 s, the original's mating2EndTime)

Timeouts (a flag in the original, pivot.md §1.5, §10.12) end a trial that cannot progress:
Approach without contact, Rotation without pivoting, Snap without a snap event go to ``End``;
the ground truth then says failure. Guards send any state to ``Abort`` (hold position): a
non-finite wrench, or a force above the profile's limit (60 N by default).

With a ``recovery`` (:class:`pivot.recovery.InLoopRecovery`, ``snapsense run --recover``) the
automaton declares a ``Recover`` state (not logged in ``R_State.dat``): the timeouts above go
to ``Recover`` instead of ``End`` (and, when the recovery has a verifier, a failure verdict at
the end of Mating). ``Recover`` backs off along the approach axis, diagnoses the attempt's
wrench log and either re-enters Approach with a corrected target (at most N times) or aborts
with the reason. The guards stay active in every state, ``Recover`` included. Approach's time
gates read the time since the current attempt started (:func:`time_in_attempt`), equal to the
trial time without retries.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from pivot.automaton import Automaton, Guard, State, Transition
from pivot.predicates import (
    Predicate,
    force_norm,
    held_for,
    joint,
    time_in_attempt,
    time_in_state,
    value,
    wrench,
)
from pivot.profiles import PivotProfile
from pivot.templates import (
    ForceMomentTemplate,
    GuardedPushTemplate,
    HoldTemplate,
    HybridInsertionTemplate,
    PullTestTemplate,
    Rig,
    TargetFn,
    TrackingTemplate,
)

PIVOT_STATES = ("Approach", "Rotation", "Snap", "Mating")
END = "End"
RECOVER = "Recover"


def retreat_direction_W(profile: PivotProfile) -> np.ndarray:
    """Unit vector (W) back along the approach axis: from the last waypoint toward the one
    before it (straight up with a single waypoint)."""
    wps = np.asarray(profile.waypoints, float)
    if len(wps) < 2:
        return np.array([0.0, 0.0, 1.0])
    d = wps[-2, 1:4] - wps[-1, 1:4]
    n = float(np.linalg.norm(d))
    return d / n if n > 0 else np.array([0.0, 0.0, 1.0])


def finite_wrench() -> Predicate:
    """True while every wrench axis is finite (signal ``wrench_finite`` = 1.0)."""
    return value("wrench_finite") > 0.5


def pivot_approach(
    rig: Rig,
    profile: PivotProfile,
    approach_target: TargetFn,
    insertion_target: TargetFn | None = None,
    recovery=None,
) -> Automaton:
    """The Pivot Approach automaton for ``rig`` with the numbers of ``profile``.

    ``approach_target(t)`` gives the Approach TCP target (position m, rotation) in W, with
    any deviation already applied (see :mod:`pivot.trial`). ``recovery``: an
    :class:`pivot.recovery.InLoopRecovery` to declare the ``Recover`` state (module docstring).
    """
    p = profile
    t_gate = p.approach_time_gate_fraction * p.t_last_waypoint_s
    failed = END if recovery is None else RECOVER

    to_rotation = (time_in_attempt() > t_gate) & (wrench("Fx", "S") > p.approach_fx_threshold_N)
    approach_tr = [Transition(to_rotation, "Rotation", "contact: Fx_S above threshold")]
    if p.approach_timeout_s is not None:
        approach_tr.append(Transition(time_in_attempt() > p.approach_timeout_s, failed,
                                      "approach timeout"))

    if p.rotation_q4_threshold_rad is not None:  # code-2016: joint-angle form
        to_snap: Predicate = (time_in_attempt() > p.rotation_time_gate_s) & (
            joint(4, "q4") < p.rotation_q4_threshold_rad
        )
    else:
        to_snap = (time_in_state() > p.rotation_min_time_s) & (
            wrench("My", "S") > p.rotation_my_threshold_Nm
        )
    rotation_tr = [
        Transition(to_snap, "Snap", "pivoted: near-side hooks loaded"),
        Transition(time_in_state() > p.rotation_timeout_s, failed, "rotation timeout"),
    ]

    snap_event: Predicate = (value("force_drop_rate_N_per_s") > p.snap_drop_rate_N_per_s) & (
        value("recent_peak_Fz_W") > p.snap_min_force_N
    )
    snap_tr = [
        Transition(snap_event, "Mating", "snap event"),
        # code-2016: Insertion -> SubInsertion once the part is flat (not logged)
        Transition(value("pitch_W") < p.snap_flat_pitch_rad, "SubInsertion", "part flat"),
        Transition(time_in_state() > p.snap_timeout_s, failed, "snap timeout"),
    ]
    seated = held_for(
        wrench("Fz", "W") > p.seated_force_fraction * p.subinsertion.f_ref_S_N[0],
        max(1, int(round(p.seated_hold_s / p.control_period_s))),
    )
    subinsertion_tr = [
        Transition(snap_event, "Mating", "snap event"),
        Transition(seated, "Mating", "seated: the push holds its force"),
        Transition(time_in_state() > p.snap_timeout_s, failed, "snap timeout"),
    ]

    mating_tr = [Transition(time_in_state() >= p.mating_settle_s, END, "settled")]
    if recovery is not None and recovery.verifier is not None:
        mating_tr.insert(0, Transition(recovery.failure_at_mating_end(p.mating_settle_s), RECOVER,
                                       "verifier: failure at the end of Mating"))

    base_target = insertion_target or approach_target

    def shifted(offset_m: float, tilt_rad: float = 0.0) -> TargetFn:
        def target(t: float):
            pos, R = base_target(t)
            R = np.asarray(R)
            if tilt_rad:
                # near (robot-side) edge down by tilt_rad about the cover's long axis
                R = pin.exp3(-tilt_rad * R[:, 1]) @ R
            # toward the pivot edge (the TCP frame's -z axis is the part's forward when flat)
            return np.asarray(pos) - offset_m * R[:, 2], R

        return target

    snap_target = shifted(p.snap_forward_offset_m)
    if p.snap_mode == "hybrid":

        snap_template = HybridInsertionTemplate(
            rig, snap_target, p.snap, p.snap_pose_gain_per_cycle,
            rotation_rate_rad_s=p.snap_rotation_rate_rad_s,
        )
    else:
        snap_template = ForceMomentTemplate(rig, p.snap)
    if p.subinsertion_mode == "push":
        sub_template = GuardedPushTemplate(
            rig, insertion_target or approach_target, p.push_speed_m_s, p.push_depth_m
        )
    elif p.subinsertion_mode == "hybrid":
        sub_template = HybridInsertionTemplate(
            rig, shifted(p.push_forward_offset_m, p.push_tilt_rad), p.subinsertion,
            p.snap_pose_gain_per_cycle
        )
    else:
        sub_template = ForceMomentTemplate(rig, p.subinsertion)
    if p.mating_pull_test_m > 0:
        if not p.mating_pull_test_s <= p.mating_settle_s:
            raise ValueError(f"mating_pull_test_s: the retention check must end within Mating "
                             f"(mating_settle_s {p.mating_settle_s} s), got "
                             f"{p.mating_pull_test_s}")
        mating_template = PullTestTemplate(rig, p.mating_pull_test_m, p.mating_pull_test_s)
    else:
        mating_template = HoldTemplate(rig)
    states = [
        State("Approach", TrackingTemplate(rig, approach_target), approach_tr,
              on_entry=() if recovery is None else (recovery.begin_attempt,)),
        State("Rotation", ForceMomentTemplate(rig, p.rotation), rotation_tr),
        State("Snap", snap_template, snap_tr),
        State("SubInsertion", sub_template, subinsertion_tr, logged=False),
        State("Mating", mating_template, mating_tr),
        State(END, HoldTemplate(rig), logged=False, terminal=True),
    ]
    if recovery is not None:
        from pivot.recovery import recover_state

        states.append(recover_state(rig, recovery, retreat_direction_W(p), retry_state="Approach"))
    guards = [
        Guard(~finite_wrench(), "non-finite wrench sensor value"),
        Guard(force_norm("S") > p.wrench_limit_N, f"wrench above the {p.wrench_limit_N:g} N limit"),
    ]
    if recovery is not None:  # an attempt that outlasts the trial's maximum time has failed
        guards.append(Guard(time_in_attempt() > p.max_time_s, "maximum attempt time",
                            target=RECOVER))
    return Automaton(states, initial="Approach", guards=guards)
