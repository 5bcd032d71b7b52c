"""Sweep throughput with the real pivot trial: trials per minute with 1 and 2 local workers.

Prints ONE JSON line: ``trials_per_min_1``, ``trials_per_min_2``, ``scaling`` (the ratio), plus
the trial count and wall times. Each measurement is a whole ``run_sweep`` into a fresh folder,
worker start-up included, as a user sees it. Targets (issue 7): >= 20 trials/min with 2
workers, scaling >= 1.8 on a 2-core machine. ``--n`` trials per measurement (default 48: with
24, the workers' start-up imports still weigh on the 2-worker run — measured 1.68 against
1.86 at 48 on the same quiet machine).
``load_avg_1min`` (before the run) tells whether other work shared the cores, and
``worker_cpu_s_per_trial`` (CPU seconds of the 1-worker run per trial) what a trial costs
whatever the load.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pivot.sweep import PivotTrialRunner, SweepPlan, run_sweep  # noqa: E402


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)  # finished (joined) worker processes
    return usage.ru_utime + usage.ru_stime


def trials_per_minute(plan: SweepPlan, workers: int, root: Path) -> tuple[float, float]:
    start = time.perf_counter()
    summary = run_sweep(plan, root / f"w{workers}", runner=PivotTrialRunner(), workers=workers,
                        progress=False)
    wall = time.perf_counter() - start
    if summary.n_crashed:
        raise SystemExit(f"sweep_speed: {summary.n_crashed} trials crashed; see {root}")
    return 60.0 * summary.n_finished / wall, wall


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=48, help="trials per measurement")
    args = parser.parse_args(argv)
    # small nominal-range deviations: typical trials, mostly successes
    plan = SweepPlan(n=args.n, mode="random", dx_range_m=(-0.002, 0.002),
                     dy_range_m=(-0.002, 0.002), dyaw_range_rad=(-0.05, 0.05), seed=2026)
    load_before = os.getloadavg()[0]  # the machine is shared: say how busy it was
    cpu0 = _children_cpu_s()
    with tempfile.TemporaryDirectory(prefix="sweep-speed-") as tmp:
        tpm1, wall1 = trials_per_minute(plan, 1, Path(tmp))
        cpu_per_trial = (_children_cpu_s() - cpu0) / args.n  # worker CPU, start-up included
        tpm2, wall2 = trials_per_minute(plan, 2, Path(tmp))
    print(json.dumps({"trials_per_min_1": round(tpm1, 2), "trials_per_min_2": round(tpm2, 2),
                      "scaling": round(tpm2 / tpm1, 3), "n_trials": args.n,
                      "wall_s_1": round(wall1, 2), "wall_s_2": round(wall2, 2),
                      "worker_cpu_s_per_trial": round(cpu_per_trial, 2),
                      "load_avg_1min": round(load_before, 2), "cpus": os.cpu_count()}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
