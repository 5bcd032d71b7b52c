"""Per-control-step cost: controlbasis vs pink, Panda, pose dominant + posture subordinate.

Both sides do the same work per step: forward kinematics and Jacobians at q, the pose task
(tool frame to a moving target) with a posture task below it, joint position limits over the
next step and velocity limits, one QP solve, integration. controlbasis uses
`subject_to(posture, pose, mode="task")` through `QPResolver(skip_feasible=False)` (a QP is
solved every step); pink uses FrameTask + PostureTask with its default configuration and
velocity limits through `solve_ik`. The four variants run in one process and one loop over
the same target sequence, round-robin in blocks of 50 steps (so that a slow phase of this
shared machine hits all of them alike, while each block runs with its own data in cache),
2000 timed steps each after 200 warm-up steps. Wall-clock times (perf_counter) are the
reported keys; `*_cpu_median_us` give the thread CPU time. `ours_default_*` is the library's
default resolver (`skip_feasible=True`: when the composed command already satisfies every
bound it is the exact QP optimum and no solver runs), shown for information only; the ratios
compare the always-solve variants. Prints one JSON line.

Measured 2026-12-13 (shared 2-core machine, load 4-6, Python 3.11): ours_daqp 41 us vs
pink_daqp 94 us median, ratio_daqp 0.42-0.44 over 6 runs (0.59 before the per-call trimming
from commit 4675be5 on); ours_osqp 56 us (ratio_osqp 0.05-0.06).

    pip install '.[bench]' && python benchmarks/control_step.py
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from controlbasis import (  # noqa: E402
    Effector,
    QPResolver,
    RobotModel,
    pose_controller,
    posture_controller,
    subject_to,
)

DT = 0.005
FRAME = "panda_hand_tcp"
HOME = np.array([0.0, -0.4, 0.0, -2.2, 0.0, 1.9, 0.8])


def target_at(T0: pin.SE3, k: int) -> pin.SE3:
    """A target circling 5 cm around the start pose and tilting 0.2 rad (period 2 s)."""
    a = 2 * np.pi * k * DT / 2.0
    T = pin.SE3(T0)
    T.translation = T0.translation + 0.05 * np.array([np.cos(a) - 1, np.sin(a), 0.5 * np.sin(a)])
    T.rotation = T0.rotation @ pin.exp3(np.array([0.2 * np.sin(a), 0.0, 0.0]))
    return T


class Ours:
    def __init__(self, solver: str, skip_feasible: bool = False):
        self.model = RobotModel.load(
            "panda", locked_joints={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
        )
        arm = Effector(self.model)
        self.pose = pose_controller(arm, FRAME, gain=1.0 / DT * 0.5)
        posture = posture_controller(arm, HOME, gain=1.0)
        self.controller = subject_to(posture, self.pose, mode="task")
        self.qp = QPResolver(arm, dt=DT, solver=solver, skip_feasible=skip_feasible)
        self.q = HOME.copy()
        self.solved = 0

    def step(self, target: pin.SE3) -> None:
        self.pose.reference = target
        result = self.qp.step(self.controller, self.q)
        if not result.ok:
            raise RuntimeError(result.reason)
        self.q = result.q_next
        self.solved += result.solved


class Pink:
    def __init__(self, solver: str):
        import pink
        from pink.tasks import FrameTask, PostureTask

        self.pink = pink
        model = RobotModel.load(
            "panda", locked_joints={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
        ).model
        self.configuration = pink.Configuration(model, model.createData(), HOME.copy())
        # pink's gain 0.5 per step matches our pose gain 0.5/dt
        self.frame_task = FrameTask(FRAME, position_cost=1.0, orientation_cost=1.0, gain=0.5)
        posture = PostureTask(cost=1e-3)
        posture.set_target(HOME.copy())
        self.tasks = [self.frame_task, posture]
        self.solver = solver

    def step(self, target: pin.SE3) -> None:
        self.frame_task.set_target(target)
        v = self.pink.solve_ik(self.configuration, self.tasks, DT, solver=self.solver)
        self.configuration.integrate_inplace(v, DT)  # integrates and updates kinematics


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--warmup", type=int, default=200)
    parser.add_argument("--block", type=int, default=50)
    args = parser.parse_args()

    variants = {
        "ours_osqp": Ours("osqp"),
        "ours_daqp": Ours("daqp"),
        "pink_osqp": Pink("osqp"),
        "pink_daqp": Pink("daqp"),
        # the library's default: no solver call when the command already meets every bound
        "ours_default": Ours("osqp", skip_feasible=True),
    }
    model = variants["ours_osqp"].model
    model.update(HOME)
    T0 = model.frame_pose(FRAME)
    total = args.warmup + args.steps
    targets = [target_at(T0, k) for k in range(total)]
    times = {name: [] for name in variants}
    cpu = {name: [] for name in variants}
    for start in range(0, total, args.block):
        for name, variant in variants.items():
            for k in range(start, min(start + args.block, total)):
                c0, t0 = time.thread_time_ns(), time.perf_counter_ns()
                variant.step(targets[k])
                t1, c1 = time.perf_counter_ns(), time.thread_time_ns()
                if k >= args.warmup:
                    times[name].append((t1 - t0) / 1e3)
                    cpu[name].append((c1 - c0) / 1e3)
    out: dict[str, object] = {"robot": "panda (7 arm joints)", "steps": args.steps}
    for name, t in times.items():
        arr = np.array(t)
        out[f"{name}_median_us"] = round(float(np.median(arr)), 1)
        out[f"{name}_p99_us"] = round(float(np.percentile(arr, 99)), 1)
        out[f"{name}_cpu_median_us"] = round(float(np.median(cpu[name])), 1)
    for solver in ("daqp", "osqp"):
        for stat, suffix in (("median", ""), ("p99", "_p99")):
            ours, pink = out[f"ours_{solver}_{stat}_us"], out[f"pink_{solver}_{stat}_us"]
            out[f"ratio_{solver}{suffix}"] = round(ours / pink, 3)
    # tracking sanity: every variant must still follow the target
    final = target_at(T0, args.warmup + args.steps - 1)
    for name, variant in variants.items():
        if name.startswith("ours"):
            variant.model.update(variant.q)
            T = variant.model.frame_pose(FRAME)
        else:
            T = variant.configuration.get_transform_frame_to_world(FRAME)
        out[f"{name}_tracking_error_mm"] = round(
            1e3 * float(np.linalg.norm(T.translation - final.translation)), 3
        )
    out["ours_default_qp_solved_fraction"] = round(
        variants["ours_default"].solved / (args.warmup + args.steps), 3
    )
    out["python"] = platform.python_version()
    out["load_average_1min"] = round(os.getloadavg()[0], 2)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
