"""Simulation speed of the full snap scene: HIRO (kinematic arm whose forward kinematics
drives the hand; its body joins the physics world only for pictures, snap-sim.md 9.0) + table +
tray + male cover with 4 cantilever snaps, wrist F/T sensor read every control step, physics
at 1 kHz, 200 Hz control, one core.

The trial is the straight insertion of robots.trials (free-air approach, then contact from
first touch through the snap to a seated hold). The joint trajectory (IK) is computed before
timing, like a controller that has its command ready; the timed loop is `SnapWorld.step`
(arm servo, per-physics-step forward kinematics and hand constraint update, wrist and hook
springs, stepSimulation, sensor read) plus reading the wrench. Best of `--repeats` runs.
Time is the process CPU time (`time.process_time`): the figure for one core, independent of
other jobs sharing the machine (the dev machine is shared; wall time is reported beside it).

Prints one JSON line: steps_per_s (physics steps per CPU second), realtime_factor (simulated
s per CPU s), the same for the contact phase, the settings, the wall-clock factor, the fast
500 Hz / 20-iteration setting of snap-sim.md 9.5, snap-sim's own scene run as a peer in
the same process (its ratio says how much of the gap is the machine's load), and the solver's
effort from one untimed run (mean PGS iterations per step in free air and in contact, and the
seated residual).

Measured (one core, CPU time, best of 5): 19-24x real time at 1 kHz on the shared dev machine
(load average 3-7), 1.4-1.6x the snap-sim peer (24.1x with the peer at 15.5 k steps/s, its
quiet-machine speed); the former flat rim seat gave 12.4x on the quiet machine (0.82x the
peer). The seat is one frictionless support point (robots/parts.py), so the seated solve
converges in ~10 PGS iterations (residual < 1e-7) instead of running all 50 on a statically
indeterminate clamp; the contact phase averages ~11 iterations per step, most of them while
the hooks slide over the catches. The 500 Hz setting: 30-50x.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the work tree's packages

from robots import hiro  # noqa: E402
from robots.kinematics import HiroKinematics  # noqa: E402
from robots.parts import CoverTrayParams  # noqa: E402
from robots.snaps import HookProfile  # noqa: E402
from robots.transforms import Pose  # noqa: E402
from robots.world import SnapWorld, WorldConfig  # noqa: E402


def joint_path(world: SnapWorld, kin: HiroKinematics, hold_s: float) -> tuple[list, int]:
    """Right-arm joint targets per control step and the index of the first contact step."""
    F = world.tray_pose_world
    q = world.joint_positions()
    z0, z1, v = 0.008, -0.004, 0.010
    q_top = kin.ik(hiro.R_PART_FRAME, F @ Pose(np.eye(3), (0, 0, z0)), q)
    T = world.control_period_s
    path = [q + (q_top - q) * (0.5 - 0.5 * np.cos(np.pi * (i + 1) / 200)) for i in range(200)]
    q = q_top
    n = int(round(((z0 - z1) / v + hold_s) / T))
    for i in range(n):
        z = max(z0 - v * (i + 1) * T, z1)
        q = kin.ik(hiro.R_PART_FRAME, F @ Pose(np.eye(3), (0, 0, z)), q)
        path.append(q.copy())
    # first contact: the hook tips (5.2 mm below the skirt) reach the rim rebate (1.4 mm)
    t_touch = (z0 - 0.0052 - 0.0014 + 0.0014) / v
    return [p[3:9] for p in path], 200 + int(t_touch / T)


def time_world(world: SnapWorld, path: list, k_contact: int, repeats: int) -> tuple[float, float,
                                                                                    bool]:
    """Best (whole, contact-phase) CPU seconds over `repeats` runs, and the final verdict."""
    best_total = best_contact = float("inf")
    engaged = False
    for _ in range(repeats):
        world.reset(0)
        t_contact = 0.0
        t0 = time.process_time()
        for k, q in enumerate(path):
            if k == k_contact:
                t_contact = time.process_time()
            world.step(q)
            world.wrench_world()
        t1 = time.process_time()
        best_total = min(best_total, t1 - t0)
        best_contact = min(best_contact, t1 - t_contact)
        engaged = world.ground_truth().engaged
    return best_total, best_contact, engaged


def solver_effort(world: SnapWorld, path: list, k_contact: int) -> dict[str, float]:
    """One untimed run with PyBullet's solver analytics: mean PGS iterations per physics step
    before contact and in contact, and the median remaining residual over the seated hold's
    last 0.2 s (the solver stops below WorldConfig.solver_residual_threshold). The world
    calls pybullet.stepSimulation itself, so the module function is wrapped for this run."""
    import pybullet as pb
    world.reset(0)
    pb.setPhysicsEngineParameter(reportSolverAnalytics=1, physicsClientId=world.cid)
    step, rows = pb.stepSimulation, []

    def step_logged(physicsClientId: int = 0):  # noqa: N803 (PyBullet's keyword)
        out = step(physicsClientId=physicsClientId)
        rows.append((sum(i["numIterationsUsed"] for i in out),
                     max([i["remainingResidual"] for i in out] or [0.0])))
        return out

    pb.stepSimulation = step_logged
    try:
        for q in path:
            world.step(q)
    finally:
        pb.stepSimulation = step
        pb.setPhysicsEngineParameter(reportSolverAnalytics=0, physicsClientId=world.cid)
    it = np.array([r[0] for r in rows], float)
    k = k_contact * world.n_sub
    tail = int(round(0.2 * world.config.physics_hz))
    return {"free_air_mean_solver_iterations": round(float(it[:k].mean()), 1),
            "contact_phase_mean_solver_iterations": round(float(it[k:].mean()), 1),
            "seated_median_residual": float(f"{np.median([r[1] for r in rows[-tail:]]):.2g}")}


def snapsim_reference(repeats: int) -> float | None:
    """Steps/s of snap-sim.md's own 4-hook scene (`snapscene.py`, 1 kHz, 50 iterations), run in
    this process as a peer: it tells how loaded the machine is (snap-sim measured 17.6 k
    steps/s on an idle core). None when ../shared is absent."""
    root = os.environ.get("SNAPSENSE_SHARED") or str(
        Path(__file__).resolve().parents[1].parent / "shared")
    folder = Path(root) / "spec" / "snap-sim"
    if not (folder / "snapscene.py").is_file():
        return None
    sys.path.insert(0, str(folder))
    try:
        import snapscene
    finally:
        sys.path.pop(0)
    best = 0.0
    for _ in range(repeats):
        s = snapscene.Scene(n_hooks=4, log_contacts=False)
        n = int(s.duration() / s.c["dt"])
        t0 = time.process_time()
        for _ in range(n):
            s.step()
            s.read()
        best = max(best, n / (time.process_time() - t0))
        s.close()
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--hold", type=float, default=1.0, help="seated hold after the push (s)")
    ap.add_argument("--config", default="{}", help="WorldConfig overrides as JSON")
    args = ap.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    world = SnapWorld(config=WorldConfig(**json.loads(args.config)))
    kin = HiroKinematics()
    path, k_contact = joint_path(world, kin, args.hold)
    # alternate our world and the peer so that both see the same machine load
    best_total = best_contact = float("inf")
    ref = None
    for _ in range(args.repeats):
        total, contact, engaged = time_world(world, path, k_contact, 1)
        best_total, best_contact = min(best_total, total), min(best_contact, contact)
        r = snapsim_reference(1)
        ref = r if ref is None or (r is not None and r > ref) else ref
    effort = solver_effort(world, path, k_contact)
    w0 = time.perf_counter()
    for q in path:
        world.step(q)
    wall = time.perf_counter() - w0
    # the fast setting of snap-sim.md 9.5: 500 Hz, 20 iterations (hooks 60 g for omega dt < 1)
    fast = SnapWorld(CoverTrayParams(hook=HookProfile(mass_kg=0.06)),
                     WorldConfig(physics_hz=500.0, control_hz=100.0, solver_iterations=20))
    fast_path, fast_k = joint_path(fast, kin, args.hold)
    fast_total, _, fast_engaged = time_world(fast, fast_path, fast_k, args.repeats)
    fast_sim = len(fast_path) * fast.control_period_s
    fast.close()
    n_steps = len(path) * world.n_sub
    sim_s = len(path) * world.control_period_s
    sim_contact = (len(path) - k_contact) * world.control_period_s
    print(json.dumps({
        "steps_per_s": round(n_steps / best_total, 1),
        "realtime_factor": round(sim_s / best_total, 2),
        "contact_phase_steps_per_s": round(sim_contact * world.config.physics_hz / best_contact, 1),
        "contact_phase_realtime_factor": round(sim_contact / best_contact, 2),
        "physics_hz": world.config.physics_hz, "control_hz": world.config.control_hz,
        "solver_iterations": world.config.solver_iterations, "simulated_s": round(sim_s, 3),
        "contact_s": round(sim_contact, 3), "engaged": engaged, "repeats": args.repeats,
        "wall_realtime_factor": round(sim_s / wall, 2), **effort,
        "fast_500hz_20it_realtime_factor": round(fast_sim / fast_total, 2),
        "fast_engaged": fast_engaged,
        "snapsim_reference_steps_per_s": None if ref is None else round(ref, 1),
        "ratio_to_snapsim_reference": None if ref is None else round(n_steps / best_total / ref, 3),
        "load_avg_1min": round(os.getloadavg()[0], 2)}))
    world.close()


if __name__ == "__main__":
    main()
