"""A scripted straight insertion (no strategy: the cover is driven straight down onto the tray
along Z_F, flat, optionally offset) and the metrics of its Fz signature. Used by the tests,
the benchmark and anyone who wants a reference signature of the parts."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robots import hiro
from robots.kinematics import HiroKinematics
from robots.transforms import Pose
from robots.world import SnapWorld


@dataclass(frozen=True)
class StraightInsertion:
    """Motion of the cover frame M in F: flat, from `start_height_m` above the seat, down at
    `speed_m_s` to `overtravel_m` below the seat (the wrist compliance then presses with
    k_w * overtravel), then hold for `hold_s`; `offset_m` is the lateral (X_F, Y_F) offset."""

    offset_m: tuple[float, float] = (0.0, 0.0)
    start_height_m: float = 0.008
    overtravel_m: float = 0.004
    speed_m_s: float = 0.010
    hold_s: float = 0.4
    approach_s: float = 1.0


def run_straight_insertion(world: SnapWorld, motion: StraightInsertion = StraightInsertion(),
                           kin: HiroKinematics | None = None) -> dict[str, np.ndarray]:
    """Drive the world along `motion` (the world is used as it is: call reset first).

    Returns per control step: t (s), wrench_sensor, wrench_world (N, N m), seat_gap (m),
    hooks_engaged, engaged, penetration (m), in_contact; and wrench_world_1khz (every physics
    step, tared, in W axes) with t_1khz."""
    kin = kin or HiroKinematics()
    F = world.tray_pose_world
    dx, dy = motion.offset_m
    q = world.joint_positions()

    def target(z: float) -> Pose:
        return F @ Pose(np.eye(3), (dx, dy, z))

    # free-air approach to the start pose
    q_top = kin.ik(hiro.R_PART_FRAME, target(motion.start_height_m), q)
    n_app = max(1, int(round(motion.approach_s / world.control_period_s)))
    q0 = q.copy()
    for i in range(n_app):
        s = (i + 1) / n_app
        world.step(q0 + (q_top - q0) * (0.5 - 0.5 * np.cos(np.pi * s)))
    q = q_top
    t_move = (motion.start_height_m + motion.overtravel_m) / motion.speed_m_s
    n = int(round((t_move + motion.hold_s) / world.control_period_s))
    out: dict[str, list] = {k: [] for k in ("t", "wrench_sensor", "wrench_world", "seat_gap",
                                            "hooks_engaged", "engaged", "penetration",
                                            "overlap", "in_contact", "wrench_world_1khz", "t_1khz")}
    dt = world.dt
    for i in range(n):
        z = max(motion.start_height_m - motion.speed_m_s * (i + 1) * world.control_period_s,
                -motion.overtravel_m)
        q = kin.ik(hiro.R_PART_FRAME, target(z), q)
        world.step(q)
        gt = world.ground_truth()
        R = world.sensor_pose_world().R
        out["t"].append(world.time_s)
        out["wrench_sensor"].append(world.wrench_sensor())
        out["wrench_world"].append(world.wrench_world())
        out["seat_gap"].append(gt.seat_gap_m)
        out["hooks_engaged"].append(gt.hooks_engaged)
        out["engaged"].append(gt.engaged)
        out["penetration"].append(gt.penetration_m)
        out["overlap"].append(gt.overlap_m)
        out["in_contact"].append(gt.in_contact)
        raw = world.wrench_sensor_physics_rate()
        out["wrench_world_1khz"].extend(np.hstack([raw[:, :3] @ R.T, raw[:, 3:] @ R.T]))
        t0 = world.time_s - world.control_period_s
        out["t_1khz"].extend(t0 + dt * np.arange(1, world.n_sub + 1))
    return {k: np.asarray(v) for k, v in out.items()}


def insertion_signature(log: dict[str, np.ndarray], hold_s: float = 0.2) -> dict[str, float]:
    """Metrics of the insertion force Fz_W (pivot.md 4.3 sign: pushing down is +).

    peak_N: largest force before all hooks engage; rise_from_N: the force 50 ms before the
    contact; crest_drop_N_per_s: steepest fall (control-rate samples) within 50 ms after the
    peak; click_N: largest positive jump between consecutive 1 kHz samples within 40 ms after
    the release (the seat impact); seated_N / seated_std_N: mean / std over the last
    `hold_s`; engaged_final / seat_gap_final_m from the ground truth."""
    t, f = log["t"], log["wrench_world"][:, 2]
    dt = float(t[1] - t[0])
    eng = np.asarray(log["hooks_engaged"])
    n_hooks = int(eng.max()) if eng.size else 0
    rel = np.where(eng >= max(n_hooks, 1))[0]
    i_rel = int(rel[0]) if (len(rel) and n_hooks > 0) else len(t)
    pre = f[:i_rel] if i_rel > 0 else f
    i_pk = int(np.argmax(pre))
    w = f[i_pk:min(len(f), i_pk + int(round(0.05 / dt)) + 1)]
    drop = float(-(np.diff(w) / dt).min()) if len(w) > 1 else 0.0
    contact = np.where(np.asarray(log["in_contact"]))[0]
    i_c = int(contact[0]) if len(contact) else 0
    rise_from = float(f[max(0, i_c - int(round(0.05 / dt)))])
    click = float("nan")
    if i_rel < len(t):
        t1, f1 = log["t_1khz"], log["wrench_world_1khz"][:, 2]
        t_rel = t[i_rel] - dt
        m = (t1 >= t_rel) & (t1 <= t_rel + 0.04)
        if m.sum() > 1:
            click = float(np.diff(f1[m]).max())
    n_hold = max(2, int(round(hold_s / dt)))
    return {"peak_N": float(pre[i_pk]), "t_peak_s": float(t[i_pk]), "rise_from_N": rise_from,
            "crest_drop_N_per_s": drop, "click_N": click,
            "seated_N": float(f[-n_hold:].mean()), "seated_std_N": float(f[-n_hold:].std()),
            "engaged_final": bool(log["engaged"][-1]),
            "seat_gap_final_m": float(log["seat_gap"][-1]),
            "max_penetration_m": float(np.max(log["penetration"])),
            "max_overlap_m": float(np.max(log["overlap"])),
            "released": bool(i_rel < len(t))}
