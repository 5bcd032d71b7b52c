"""A new snap type with a new strategy, declared with the same automaton API as the Pivot
Approach: HIRO presses a round cap with a continuous ring bead (``robots.annular``) into its
socket.

The strategy ("straight press") is three states:

    Approach  tracking (pose controller through the QP): lift, over the socket, flat, down
        -> Press   when the contact force Fz_W exceeds 3 N
    Press     force-dominant, orientation-subordinate press: 30 N along the vertical with
              x, y and the attitude held (the hybrid pi_CI template)
        -> Mating  on the snap impulse (filtered Fz_W falling faster than 1000 N/s) or when
                   the press holds its force for 0.5 s
    Mating    hold for 0.5 s -> End

Run:  python examples/annular_snap.py  [--seed N] [--out DIR]
Prints the state start times and the ground truth; exits 0 on success, 1 on failure.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from controlbasis.qp import QPResolver
from controlbasis.sensors import FrameSensor, WrenchSensor
from pivot.automaton import Automaton, Guard, State, Transition
from pivot.logs import TrialLog, write_trial
from pivot.predicates import Signals, force_norm, held_for, time, time_in_state, value, wrench
from pivot.profiles import BUTTER2_9HZ5, StateGains
from pivot.sensing import WrenchFilter
from pivot.templates import HoldTemplate, HybridInsertionTemplate, Rig, TrackingTemplate
from pivot.trial import FallDetector
from pivot.waypoints import rot_from_rpy, rpy_from_rot
from pivot.world import HiroSnapWorld, hiro_arm_model, seated_tcp_W

DT = 0.005


def straight_press(rig: Rig, above, seated) -> Automaton:
    """The annular-snap strategy: a short declaration on the generic automaton."""
    press = StateGains((30.0, 0.0, 0.0), (0.0, 0.0, 0.0), 5e-5, 0.0, force_axes_W=(0, 0, 1))
    snap = (value("force_drop_rate_N_per_s") > 1000.0) & (value("recent_peak_Fz_W") > 10.0)
    return Automaton(
        [
            State("Approach", TrackingTemplate(rig, above), [
                Transition(wrench("Fz", "W") > 3.0, "Press", "contact"),
                Transition(time() > 8.0, "End", "approach timeout")]),
            State("Press", HybridInsertionTemplate(rig, seated, press), [
                Transition(snap, "Mating", "snap impulse"),
                Transition(held_for(wrench("Fz", "W") > 24.0, 100), "Mating", "seated"),
                Transition(time_in_state() > 4.0, "End", "press timeout")]),
            State("Mating", HoldTemplate(rig), [Transition(time_in_state() >= 0.5, "End")]),
            State("End", terminal=True, logged=False),
        ],
        initial="Approach",
        guards=[Guard(force_norm() > 60.0, "wrench above 60 N"),
                Guard(value("wrench_finite") < 0.5, "non-finite wrench")],
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None, help="also write the lab-format logs")
    args = ap.parse_args(argv)

    from robots.annular import AnnularCapParams

    model, arm = hiro_arm_model()
    q = np.asarray(__import__("pivot.profiles").profiles.INITIAL_POSTURE_SIM, float)
    world = HiroSnapWorld(parts=AnnularCapParams(), lateral_compliance=True)
    world.reset(args.seed, q)
    filtered = np.zeros(6)
    rig = Rig(model, arm, WrenchSensor(model, world.sensor_frame, lambda: filtered),
              FrameSensor(model, world.tool_frame), world.sensor_frame,
              arm.joint_names[:3], arm.joint_names[3:], DT)
    model.update(q)
    p0 = rig.tcp.position().copy()
    r0 = rpy_from_rot(rig.tcp.rotation())
    goal = seated_tcp_W()          # the TCP when the cap is seated (M = F)
    flat = rot_from_rpy(0.0, -math.pi / 2, 0.0)

    from pivot.waypoints import ApproachTrajectory

    up = goal[2] + 0.015
    wps = np.array([
        (1.5, p0[0], p0[1], up, 0.0, -math.pi / 2, 0.0),          # lift clear of the socket
        (3.0, goal[0], goal[1], up, 0.0, -math.pi / 2, 0.0),      # over the socket
        (4.0, goal[0], goal[1], goal[2] + 0.003, 0.0, -math.pi / 2, 0.0),
    ])
    traj = ApproachTrajectory(np.concatenate([p0, r0]), wps)

    def above(t: float):
        xyz, rpy, _, _ = traj.sample(t)
        if t > 4.0:  # then guarded descent at 2 mm/s
            xyz = xyz - np.array([0.0, 0.0, min(0.002 * (t - 4.0), 0.004)])
        return xyz, rot_from_rpy(*rpy)

    def seated(t: float):
        return goal, flat

    automaton = straight_press(rig, above, seated)
    wf, fall, qp, log = WrenchFilter(*BUTTER2_9HZ5), FallDetector(DT), QPResolver(arm, DT), \
        TrialLog()
    for k in range(int(12.0 / DT)):
        t = k * DT
        filtered[:] = wf.update(world.wrench_sensor())
        model.update(q)
        R = model.frame_rotation(world.sensor_frame)
        w_W = np.concatenate([R @ filtered[:3], R @ filtered[3:]])
        rate, peak = fall.update(float(w_W[2]))
        sig = Signals(t, automaton.time_in_state(t) if k else 0.0, filtered.copy(), w_W, q.copy(),
                      {"force_drop_rate_N_per_s": rate, "recent_peak_Fz_W": peak,
                       "wrench_finite": float(np.all(np.isfinite(filtered)))})
        if k == 0:
            automaton.start(sig)
        ctrl = automaton.current.controller
        if ctrl is not None and not automaton.finished:
            res = qp.solve(ctrl.command(t), q)
            if not res.ok:
                automaton.abort(sig, f"QP failure: {res.reason}")
            else:
                q = np.asarray(res.q_next, float)
        automaton.evaluate(sig)
        log.append(t, w_W, filtered, np.concatenate([rig.tcp.position(),
                                                     rpy_from_rot(rig.tcp.rotation())]),
                   q, automaton.current.name)
        if automaton.finished:
            break
        world.step(q)
    truth = world.ground_truth()
    world.close()
    times = [(e.name, round(e.t_start, 3)) for e in automaton.history]
    outcome = "success" if truth["engaged"] else "failure"
    print(f"annular snap (straight press): states {times}")
    print(f"segments engaged {truth['hooks_engaged']}/{len(truth['hooks'])}, seat gap "
          f"{truth['seat_gap_m'] * 1e3:.2f} mm, abort: {automaton.abort_reason}")
    print(f"outcome (ground truth): {outcome.upper()}")
    if args.out is not None:
        logged = [t0 for n, t0 in times if n in ("Approach", "Press", "Mating")]
        write_trial(args.out, log, logged, {"example": "annular_snap", "seed": args.seed,
                                            "outcome": outcome, "ground_truth": truth})
    return 0 if outcome == "success" else 1


if __name__ == "__main__":
    sys.exit(main())
