"""Online pRCBHT speed: microseconds per ``OnlineVerifier.update`` over full trials.

Prints ONE JSON line: ``update_median_us`` and ``update_p99_us`` (wall time per update, the
control loop's view; targets: median <= 100 us, p99 <= 1 ms at a 5 ms control period), the same
as thread CPU time (``update_cpu_median_us``, ``update_cpu_p99_us``, ``update_cpu_p999_us``,
``update_cpu_max_us``: ``time.thread_time_ns`` around each update, what the verifier costs
without the preemptions of a shared machine), the share of updates over 1 ms of wall and of
CPU time (``share_over_1ms_wall``, ``share_over_1ms_cpu``), ``update_max_us``,
``finalize_median_ms``, ``n_updates``, ``n_trials``, ``batch_median_ms`` (``PRCBHT.predict`` of
the same trials, for comparison, in the same process) and the machine's ``load_avg_1min``.

Trials: every ``--every``-th trial (sorted) of ``$SNAPSENSE_SHARED/data`` or
``<repo>/../shared/data``, else the shipped fixtures. The model is the bundled one.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from rcbht.online import AUTOMATON_STATES, OnlineVerifier  # noqa: E402
from rcbht.prcbht import load_bundled  # noqa: E402
from rcbht.trial import find_trials, read_trial  # noqa: E402


def trial_folders(every: int) -> list[Path]:
    env = os.environ.get("SNAPSENSE_SHARED")
    shared = Path(env) if env else REPO.parent / "shared"
    roots = [shared / "data" / s for s in ("hiro_sim", "real_hiro")]
    roots = [r for r in roots if r.is_dir()] or [REPO / "tests" / "fixtures" / "authors"]
    return find_trials(roots)[::every]


def time_trial(trial, model) -> tuple[np.ndarray, np.ndarray, float]:
    """Wall and CPU ns per update, and the finalize wall time [s]."""
    times = [float(v) for v in trial.state_times_s[:4]]
    ov = OnlineVerifier(model, period_s=trial.period_s, t0_s=times[0], name=trial.name)
    pending = list(zip(AUTOMATON_STATES[1:], times[1:], strict=False))
    n = trial.n_samples
    wall = np.zeros(n, dtype=np.int64)
    cpu = np.zeros(n, dtype=np.int64)
    clock, tclock = time.perf_counter_ns, time.thread_time_ns
    for i, (t, w) in enumerate(zip(trial.time_s.tolist(), trial.wrench.tolist(), strict=True)):
        while pending and pending[0][1] <= t:
            ov.enter_state(*pending.pop(0))
        c0, w0 = tclock(), clock()
        ov.update(t, w)
        wall[i] = clock() - w0
        cpu[i] = tclock() - c0
    f0 = time.perf_counter()
    ov.finalize()
    return wall, cpu, time.perf_counter() - f0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--every", type=int, default=10, help="use every N-th trial (default 10)")
    args = ap.parse_args(argv)
    model = load_bundled()
    walls, cpus, fins, batch = [], [], [], []
    n_trials = 0
    for d in trial_folders(max(1, args.every)):
        try:
            trial = read_trial(d)
            b0 = time.perf_counter()
            model.predict(trial)
            b1 = time.perf_counter()
            wall, cpu, fin = time_trial(trial, model)
        except Exception:  # noqa: BLE001 - trials the batch cannot process are skipped
            continue
        batch.append(b1 - b0)
        walls.append(wall)
        cpus.append(cpu)
        fins.append(fin)
        n_trials += 1
    if not walls:
        print(json.dumps({"error": "no trial could be processed"}))
        return 1
    wall = np.concatenate(walls) / 1e3
    cpu = np.concatenate(cpus) / 1e3
    out = {
        "update_median_us": round(float(np.median(wall)), 1),
        "update_p99_us": round(float(np.percentile(wall, 99)), 1),
        "update_cpu_median_us": round(float(np.median(cpu)), 1),
        "update_cpu_p99_us": round(float(np.percentile(cpu, 99)), 1),
        "update_cpu_p999_us": round(float(np.percentile(cpu, 99.9)), 1),
        "update_cpu_max_us": round(float(cpu.max()), 1),
        "share_over_1ms_wall": round(float((wall > 1000.0).mean()), 5),
        "share_over_1ms_cpu": round(float((cpu > 1000.0).mean()), 5),
        "update_max_us": round(float(wall.max()), 1),
        "finalize_median_ms": round(1e3 * statistics.median(fins), 2),
        "batch_median_ms": round(1e3 * statistics.median(batch), 2),
        "n_updates": int(wall.size),
        "n_trials": n_trials,
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
