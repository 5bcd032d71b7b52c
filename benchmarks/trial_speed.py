"""Wall time of one nominal Pivot Approach trial (HIRO, 4-snap cover), one core.

Prints ONE JSON line: wall_s_per_trial (median over --n trials, logs not written),
realtime_factor (simulated seconds per wall second), sim_s_per_trial, n_trials, outcomes.
Target (issue 10): <= 5 s wall per trial, >= 20x real time.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the work tree's packages

from pivot.trial import TrialConfig, run_trial  # noqa: E402
from pivot.world import HiroSnapWorld  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=3, help="number of trials (default 3)")
    args = ap.parse_args()
    world = HiroSnapWorld()  # built once, reset per trial (as a sweep worker does)
    walls, sims, outcomes = [], [], []
    for seed in range(args.n):
        t0 = time.perf_counter()
        r = run_trial(TrialConfig(seed=seed), world=world)
        walls.append(time.perf_counter() - t0)
        sims.append(r.duration_s)
        outcomes.append(r.outcome)
    world.close()
    wall = statistics.median(walls)
    sim = statistics.median(sims)
    print(json.dumps({
        "wall_s_per_trial": round(wall, 3),
        "realtime_factor": round(sim / wall, 2),
        "sim_s_per_trial": round(sim, 3),
        "n_trials": args.n,
        "outcomes": outcomes,
    }))


if __name__ == "__main__":
    main()
