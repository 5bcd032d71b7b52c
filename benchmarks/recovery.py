"""Recovery benchmark (issue 11): one JSON line.

A fixed grid of single-component deviations (seed 4; the bundled diagnoser was fitted on our
sweeps of other seeds), each run once by the nominal strategy and once with in-loop recovery
(``snapsense run --recover``: the automaton's Recover state, at most 2 retries, one continuous
run). Keys: ``success_nominal`` and ``success_recover`` (rates over the grid, simulator ground
truth), ``mean_attempts`` (with recovery), ``extra_s_per_recovery`` (mean simulated seconds
spent before the successful attempt — the failed attempts and their back-offs, trial.json
``recovery.t_last_attempt_s``, as the sweep manifest's ``extra_s`` — over the trials recovery
turned into successes; null if none; ``extra_s_vs_nominal_run``: the same trials' run length
minus the nominal, failed, run's), ``diagnose_ms`` (mean wall ms of one diagnosis of an
in-memory attempt log),
plus the safety figures ``success_turned_failure``, ``max_retries_used`` and
``max_retry_force_N`` (largest |F| of any retry or back-off sample; the wrench limit is
``wrench_limit_N``), ``grid``, ``per_trial`` and ``wall_s``.

Usage: ``python benchmarks/recovery.py [--diagnoser M] [--max-retries N]``. Takes a few
minutes on one core.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

GRID = [(0.0, 0.0, 0.0), (0.0, 0.0, 0.3), (0.0, 0.0, -0.3), (0.0, 0.0, 0.15),
        (0.006, 0.0, 0.0), (0.008, 0.0, 0.0), (0.0, 0.008, 0.0)]
SEED = 4


def main(argv: list[str] | None = None) -> int:
    from pivot.recovery import build_recovery
    from pivot.trial import TrialConfig, run_trial

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--diagnoser", type=Path, help="diagnoser JSON (default: bundled)")
    ap.add_argument("--max-retries", type=int, default=2)
    args = ap.parse_args(argv)
    wall0 = time.perf_counter()
    rows = []
    for dx, dy, dyaw in GRID:
        cfg = TrialConfig(dx=dx, dy=dy, dyaw=dyaw, seed=SEED)
        nominal = run_trial(cfg)
        rec = build_recovery(args.max_retries, args.diagnoser)
        res = run_trial(cfg, recovery=rec)
        log = res.recovery
        retry_forces = [f for a in log["attempts"][1:] for f in [a["peak_force_N"]]
                        if f is not None]
        retry_forces += [a["backoff_peak_force_N"] for a in log["attempts"]
                         if a["backoff_peak_force_N"] is not None]
        rows.append({
            "dx": dx, "dy": dy, "dyaw": dyaw, "nominal": nominal.outcome,
            "nominal_end": nominal.end_reason, "recover": res.outcome,
            "attempts": log["n_attempts"], "extra_s": log["t_last_attempt_s"],
            "extra_s_vs_nominal_run": round(res.duration_s - nominal.duration_s, 3),
            "end_reason": res.end_reason, "stop_reason": log["stop_reason"],
            "diagnoses": [{"type": a["diagnosis"]["type"], "sign": a["diagnosis"]["sign"],
                           "magnitude": a["diagnosis"]["magnitude"],
                           "confidence": a["diagnosis"]["confidence"]}
                          for a in log["attempts"] if a["diagnosis"]],
            "diagnose_ms": [a["diagnose_ms"] for a in log["attempts"] if a["diagnose_ms"]],
            "max_retry_force_N": max(retry_forces) if retry_forces else None,
            "wrench_limit_N": res.profile.wrench_limit_N,
        })
    n = len(rows)
    recovered = [r for r in rows if r["nominal"] != "success" and r["recover"] == "success"]
    diag = [s for r in rows for s in r["diagnose_ms"]]
    forces = [r["max_retry_force_N"] for r in rows if r["max_retry_force_N"] is not None]
    print(json.dumps({
        "success_nominal": round(sum(r["nominal"] == "success" for r in rows) / n, 4),
        "success_recover": round(sum(r["recover"] == "success" for r in rows) / n, 4),
        "mean_attempts": round(sum(r["attempts"] for r in rows) / n, 3),
        "extra_s_per_recovery": (round(sum(r["extra_s"] for r in recovered) / len(recovered), 3)
                                 if recovered else None),
        "diagnose_ms": round(sum(diag) / len(diag), 1) if diag else None,
        "extra_s_vs_nominal_run": (round(sum(r["extra_s_vs_nominal_run"] for r in recovered)
                                         / len(recovered), 3) if recovered else None),
        "success_turned_failure": sum(r["nominal"] == "success" and r["recover"] != "success"
                                      for r in rows),
        "max_retries_used": max(r["attempts"] for r in rows) - 1,
        "max_retry_force_N": round(max(forces), 2) if forces else None,
        "wrench_limit_N": rows[0]["wrench_limit_N"], "n_trials": n, "seed": SEED,
        "max_retries": args.max_retries, "grid": [list(g) for g in GRID], "per_trial": rows,
        "wall_s": round(time.perf_counter() - wall0, 1),
    }))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
