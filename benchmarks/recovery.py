"""Recovery benchmark (issue 11): one JSON line.

A fixed grid of single-component deviations (seed 4; the bundled diagnoser was fitted on our
sweeps of seeds 1-3 at these and other offsets), each run once by the nominal strategy and once
with diagnose-and-retry (``pivot.recovery``, at most 2 retries). Keys: ``success_nominal`` and
``success_recover`` (rates over the grid, simulator ground truth), ``mean_attempts`` (with
recovery), ``extra_s_per_recovery`` (mean simulated extra seconds over the trials that recovery
turned into successes; null if none), ``diagnose_ms`` (mean wall ms of one diagnosis, taxonomy
and pRCBHT included), plus ``grid``, ``per_trial`` and ``wall_s``.

The nominal run of a deviation is attempt 0 of its recovering run (same config, same bytes), so
each deviation costs one to three trials. Takes a few minutes on one core.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

GRID = [(0.0, 0.0, 0.0), (0.0, 0.0, 0.3), (0.0, 0.0, -0.3), (0.008, 0.0, 0.0), (0.0, 0.008, 0.0),
        (0.0, 0.0, 0.15)]
SEED = 4


def main() -> int:
    from pivot.recovery import RecoveryPolicy, bundled_diagnoser_path, run_with_recovery
    from pivot.trial import TrialConfig
    from rcbht.diagnosis import DeviationDiagnoser

    wall0 = time.perf_counter()
    diagnoser = DeviationDiagnoser.load(bundled_diagnoser_path())
    policy = RecoveryPolicy(max_retries=2)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, (dx, dy, dyaw) in enumerate(GRID):
            res = run_with_recovery(
                TrialConfig(out_dir=Path(tmp) / f"t{k}", dx=dx, dy=dy, dyaw=dyaw, seed=SEED),
                diagnoser, policy)
            rows.append({"dx": dx, "dy": dy, "dyaw": dyaw,
                         "nominal": res.attempts[0].result.outcome, "recover": res.outcome,
                         "attempts": res.n_attempts, "extra_s": res.extra_time_s,
                         "stop_reason": res.stop_reason,
                         "diagnose_s": [a.diagnose_s for a in res.attempts if a.diagnosis]})
    n = len(rows)
    recovered = [r for r in rows if r["nominal"] != "success" and r["recover"] == "success"]
    diag = [s for r in rows for s in r["diagnose_s"]]
    print(json.dumps({
        "success_nominal": sum(r["nominal"] == "success" for r in rows) / n,
        "success_recover": sum(r["recover"] == "success" for r in rows) / n,
        "mean_attempts": sum(r["attempts"] for r in rows) / n,
        "extra_s_per_recovery": (sum(r["extra_s"] for r in recovered) / len(recovered)
                                 if recovered else None),
        "diagnose_ms": 1000 * sum(diag) / len(diag) if diag else None,
        "n_trials": n, "seed": SEED, "max_retries": policy.max_retries,
        "grid": [list(g) for g in GRID], "per_trial": rows,
        "wall_s": time.perf_counter() - wall0,
    }))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
