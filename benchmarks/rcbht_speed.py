"""RCBHT speed over the authors' trials: all layers, six axes, per trial.

Prints ONE JSON line with ``layers_median_ms`` (median ms per trial of ``rcbht.analyze``:
primitives, compositions, LLBs, HLB; reading the files is not timed), ``trials_per_s``,
``n_trials``, ``layers_median_ms_2000`` (median over trials of 1,800-2,200 samples; target
<= 20 ms), and per-layer medians ``layer_median_ms``.  Trials come from
``$SNAPSENSE_SHARED/data`` or ``<repo>/../shared/data``, else from the shipped fixtures.

Structure: one ``bench_<stage>(trials) -> dict`` function per stage, merged in ``main``; add a
stage (e.g. ``full_median_ms``, ``verifier_median_ms``) as one more function and one line in
``STAGES``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from rcbht import behaviours, compositions, hlb, primitives  # noqa: E402
from rcbht.profiles import get_profile  # noqa: E402
from rcbht.taxonomy import analyze  # noqa: E402
from rcbht.trial import Trial, find_trials, read_trial, trial_state_vector  # noqa: E402


def trial_folders(limit: int | None = None) -> list[Path]:
    env = os.environ.get("SNAPSENSE_SHARED")
    shared = Path(env) if env else REPO.parent / "shared"
    roots = [shared / "data" / s for s in ("hiro_sim", "real_hiro")]
    roots = [r for r in roots if r.is_dir()] or [REPO / "tests" / "fixtures" / "authors"]
    folders = find_trials(roots)
    return folders[:limit] if limit else folders


def load_trials(folders: list[Path]) -> list[Trial]:
    trials = []
    for d in folders:
        try:
            trials.append(read_trial(d))
        except Exception:  # defective inputs (3 of the shared trials) are not timed
            continue
    return trials


def _median_ms(times_s: list[float]) -> float:
    return round(1000.0 * statistics.median(times_s), 3)


def bench_layers(trials: list[Trial], repeats: int = 3) -> dict:
    """``analyze`` per trial, best of ``repeats`` (robust to other load on a shared machine);
    ``trials_per_s`` counts every repeat."""
    profile = get_profile("rcbht-2016")
    analyze(trials[0], profile)  # warm-up (imports, caches)
    per_trial, per_trial_cpu, sizes = [], [], []
    start = time.perf_counter()
    for trial in trials:
        best = best_cpu = float("inf")
        for _ in range(repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                analyze(trial, profile)
            except Exception:
                break
            best = min(best, time.perf_counter() - t0)
            best_cpu = min(best_cpu, time.process_time() - c0)
        if best < float("inf"):
            per_trial.append(best)
            per_trial_cpu.append(best_cpu)
            sizes.append(trial.n_samples)
    total = time.perf_counter() - start
    near_2000 = [t for t, n in zip(per_trial, sizes, strict=True) if 1800 <= n <= 2200]
    near_2000_cpu = [t for t, n in zip(per_trial_cpu, sizes, strict=True) if 1800 <= n <= 2200]
    return {
        "layers_median_ms": _median_ms(per_trial),
        "trials_per_s": round(len(per_trial) * repeats / total, 2),
        "n_trials": len(per_trial),
        "layers_median_ms_2000": _median_ms(near_2000) if near_2000 else None,
        # CPU time of this process: what the wall figures tend to on an idle machine
        "layers_median_cpu_ms": _median_ms(per_trial_cpu),
        "layers_median_cpu_ms_2000": _median_ms(near_2000_cpu) if near_2000_cpu else None,
        "n_trials_2000": len(near_2000),
        "median_samples": int(statistics.median(sizes)),
    }


def bench_per_layer(trials: list[Trial]) -> dict:
    """Median ms per trial of each layer separately (where the time goes)."""
    profile = get_profile("rcbht-2016")
    acc: dict[str, list[float]] = {"primitives": [], "compositions": [], "llbs": [], "hlb": []}
    for trial in trials:
        try:
            sd = trial_state_vector(trial)
            t0 = time.perf_counter()
            prims = primitives.segment_axes(trial.time_s, trial.wrench, profile)
            t1 = time.perf_counter()
            mcs = [compositions.composition_stages(p.clean, sd, profile)[-1] for p in prims]
            t2 = time.perf_counter()
            llbs = [behaviours.low_level_behaviours(m, profile.behaviours).final for m in mcs]
            t3 = time.perf_counter()
            try:
                hlb.high_level_behaviours(llbs, sd, profile.hlb)
            except hlb.HLBStateAssignmentError:
                pass
            t4 = time.perf_counter()
        except Exception:
            continue
        for key, dt in zip(acc, (t1 - t0, t2 - t1, t3 - t2, t4 - t3), strict=True):
            acc[key].append(dt)
    return {"layer_median_ms": {k: _median_ms(v) for k, v in acc.items() if v}}


def bench_verifier(trials: list[Trial]) -> dict:
    """SnapVerifier on top of the layers: features + verdict per trial (the taxonomy itself is
    not timed), and the time to fit on all labelled trials (features from the matrices, model
    selection, calibration, failed-state head)."""
    from rcbht.evaluation import discover_manifests, read_labels
    from rcbht.features import matrices_from_taxonomy
    from rcbht.verifier import SnapVerifier

    profile = get_profile("rcbht-2016")
    mats, sizes = [], []
    for trial in trials:
        try:
            tax = analyze(trial, profile)
        except Exception:
            continue
        mats.append(matrices_from_taxonomy(tax, trial.state_times_s, trial.t_end_s, trial.name))
        sizes.append(trial.n_samples)
    labels = read_labels(discover_manifests([t.path for t in trials]))
    lab = [labels[m.name].success if m.name in labels else None for m in mats]
    train = [(m, "success" if v else "failure") for m, v in zip(mats, lab, strict=True)
             if v is not None]
    out: dict = {"verifier_fit_s": None, "verifier_median_ms": None}
    if len({y for _, y in train}) == 2:
        # warm-up (imports, thread-pool probe) on a few trials of each class, not timed
        few = [t for t in train if t[1] == "success"][:6] + [t for t in train
                                                              if t[1] == "failure"][:6]
        SnapVerifier().fit([m for m, _ in few], [y for _, y in few])
        t0, c0 = time.perf_counter(), time.process_time()
        model = SnapVerifier().fit([m for m, _ in train], [y for _, y in train])
        out["verifier_fit_s"] = round(time.perf_counter() - t0, 3)
        out["verifier_fit_cpu_s"] = round(time.process_time() - c0, 3)
        # the same fit split in its two parts: features of every trial, then the models
        probe = SnapVerifier()
        c0 = time.process_time()
        prefix = probe.prefix_features([m for m, _ in train])
        out["verifier_fit_features_cpu_s"] = round(time.process_time() - c0, 3)
        c0 = time.process_time()
        probe.fit_features(prefix, [y for _, y in train])
        out["verifier_fit_models_cpu_s"] = round(time.process_time() - c0, 3)
        out["verifier_fit_n"] = len(train)
        out["verifier_model"] = model.candidate_
    else:  # no labels (fixtures only): time the predictions of a model fitted on the fly
        model = SnapVerifier(model_type="logistic_regression").fit(
            mats, ["success" if i % 2 else "failure" for i in range(len(mats))])
    model.verify(mats[:1], top_k=8)  # warm-up
    per_trial, per_trial_cpu = [], []
    for m in mats:
        t0, c0 = time.perf_counter(), time.process_time()
        model.verify([m], top_k=8)
        per_trial.append(time.perf_counter() - t0)
        per_trial_cpu.append(time.process_time() - c0)
    near = [1800 <= n <= 2200 for n in sizes]
    near_2000 = [t for t, ok in zip(per_trial, near, strict=True) if ok]
    near_2000_cpu = [t for t, ok in zip(per_trial_cpu, near, strict=True) if ok]
    out["verifier_median_ms"] = _median_ms(near_2000 or per_trial)
    out["verifier_median_cpu_ms"] = _median_ms(near_2000_cpu or per_trial_cpu)
    out["verifier_median_ms_all"] = _median_ms(per_trial)
    return out


def bench_full(trials: list[Trial]) -> dict:
    """pRCBHT end to end per trial: layers (``analyze``) + Bayes filter + HLB beliefs + SVL
    verdict (``PRCBHT.predict``), with the bundled model (``rcbht verify``'s default) and with
    the default ``rcbht-2016`` filter; ``prcbht_median_ms`` is the probabilistic part alone."""
    from rcbht.prcbht import PRCBHT, to_llb_trial
    from rcbht.prcbht_cli import bundled_model_path
    from rcbht.svl import PAPER_THRESHOLDS

    path = bundled_model_path()
    bundled = (PRCBHT.load(path) if path.is_file()
               else PRCBHT.from_shipped_tables(PAPER_THRESHOLDS))
    code = PRCBHT.from_shipped_tables(PAPER_THRESHOLDS, profile="rcbht-2016")
    full, prob, prob_code, sizes = [], [], [], []
    for trial in trials:
        try:
            t0 = time.perf_counter()
            llb = to_llb_trial(trial)
            t1 = time.perf_counter()
            bundled.predict(llb)
            t2 = time.perf_counter()
            code.predict(llb)
            t3 = time.perf_counter()
        except Exception:
            continue
        full.append(t2 - t0)
        prob.append(t2 - t1)
        prob_code.append(t3 - t2)
        sizes.append(trial.n_samples)
    near = [i for i, n in enumerate(sizes) if 1800 <= n <= 2200] or list(range(len(sizes)))
    return {"full_median_ms": _median_ms([full[i] for i in near]),
            "full_median_ms_all": _median_ms(full),
            "prcbht_median_ms": _median_ms([prob[i] for i in near]),
            "prcbht_code_filter_median_ms": _median_ms([prob_code[i] for i in near]),
            "full_model": bundled.profile}


STAGES: list[Callable[[list[Trial]], dict]] = [bench_layers, bench_per_layer, bench_verifier,
                                                bench_full]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--limit", type=int, default=None, help="use the first N trials only")
    args = parser.parse_args(argv)
    trials = load_trials(trial_folders(args.limit))
    if not trials:
        raise SystemExit("rcbht_speed: no trials found")
    result: dict = {}
    for stage in STAGES:
        result.update(stage(trials))
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
