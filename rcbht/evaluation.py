"""Honest accuracy of the pRCBHT beside simple baselines (``rcbht evaluate``).

Protocol: a deterministic training subset (the first N labelled successes with four state
times, by trial id, as in the paper's seven; optionally N failures picked by a hash of the
trial id, used only by the ``cv`` profile) is taken from the ``--train`` folders; every other
trial of the ``--test`` folders is a test trial. Nothing is tuned on test trials.

Methods compared on the same test trials (success = positive class):

* each pRCBHT profile (fitted on the training subset);
* ``state_file_four_times`` / ``state_file_at_least_four``: the state file has exactly / at
  least four times;
* ``original_rule``: the original code's rule verdict, all four HLBs = 1 (from the trial's
  ``rcbht_octave/result.json``, else its ``hlBehaviors.txt``); unavailable elsewhere;
* ``our_rule``: our rule-based verdict (:mod:`rcbht.hlb`, spec §6) on the same LLBs;
* ``longer_than_20s`` (warning only: recording length separates the classes in real_hiro
  because the authors cut failures short; no verdict may use it).

Reported per method: accuracy, balanced accuracy, confusion matrix, per source, and on the
trials where the state count misleads (successes with fewer than four times, failures with at
least four).
"""

from __future__ import annotations

import csv
import hashlib
import json
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rcbht.state_llbs import LLBTrial
from rcbht.training import TrainingError
from rcbht.writers import save_figure_atomic

BASELINES = ("state_file_four_times", "state_file_at_least_four", "original_rule", "our_rule",
             "longer_than_20s")
WARNING_ONLY = ("longer_than_20s",)
LONG_RECORDING_S = 20.0


class EvaluationError(ValueError):
    """Bad evaluation input (missing labels, empty sets, ...)."""


# ---------------------------------------------------------------------------------------------
# Labels

@dataclass(frozen=True)
class TrialLabel:
    trial_id: str
    success: bool
    source: str = ""
    failed_state: str | None = None
    """Manifest's failed state name (Rotation/Snap) where the log shows it."""


def _failed_state_name(text: str) -> str | None:
    text = (text or "").lower()
    for key, name in (("rotation", "Rotation"), ("snap", "Snap"), ("insertion", "Snap"),
                      ("mating", "Mating"), ("approach", "Approach")):
        if key in text:
            return name
    return None


def read_labels(paths: Iterable[str | Path]) -> dict[str, TrialLabel]:
    """trial_id -> label from manifest CSVs (columns ``trial_id``, ``label``; optional
    ``source``, ``failed_state``). A sweep's ``manifest.csv`` (``outcome`` instead of
    ``label``) is read too; its trials without an outcome (crashed) are left out."""
    out: dict[str, TrialLabel] = {}
    for path in paths:
        path = Path(path)
        try:
            with open(path, newline="") as fh:
                reader = csv.DictReader(fh)
                fields = set(reader.fieldnames or ())
                column = "label" if "label" in fields else "outcome"
                if not {"trial_id", column} <= fields:
                    raise EvaluationError(f"{path}: needs columns trial_id and label")
                for lineno, row in enumerate(reader, start=2):
                    lab = (row[column] or "").strip()
                    if column == "outcome" and lab not in ("success", "failure"):
                        continue  # a sweep trial that crashed has no ground truth
                    if lab not in ("success", "failure"):
                        raise EvaluationError(f"{path}:{lineno}: label must be success or "
                                              f"failure, got {lab!r}")
                    out[row["trial_id"]] = TrialLabel(
                        row["trial_id"], lab == "success", row.get("source", "") or "",
                        _failed_state_name(row.get("failed_state", "")))
        except OSError as exc:
            raise EvaluationError(f"{path}: cannot read labels ({exc.strerror})") from None
    return out


def discover_manifests(trial_dirs: Iterable[Path]) -> list[Path]:
    """``manifest.csv`` files in the parent folders of the trial folders."""
    found = []
    for d in trial_dirs:
        m = Path(d).resolve().parent / "manifest.csv"
        if m.is_file() and m not in found:
            found.append(m)
    return found


# ---------------------------------------------------------------------------------------------
# Metrics

def confusion(y_true: Sequence[bool], y_pred: Sequence[bool]) -> dict[str, int]:
    yt, yp = np.asarray(y_true, bool), np.asarray(y_pred, bool)
    return {"tp": int(np.sum(yt & yp)), "fn": int(np.sum(yt & ~yp)),
            "tn": int(np.sum(~yt & ~yp)), "fp": int(np.sum(~yt & yp))}


def metrics(y_true: Sequence[bool], y_pred: Sequence[bool]) -> dict[str, Any]:
    """n, accuracy, balanced accuracy (mean of the recalls of the classes present), TPR
    (success recall), TNR (failure recall), confusion matrix."""
    c = confusion(y_true, y_pred)
    n = len(y_true)
    pos, neg = c["tp"] + c["fn"], c["tn"] + c["fp"]
    tpr = c["tp"] / pos if pos else None
    tnr = c["tn"] / neg if neg else None
    rates = [r for r in (tpr, tnr) if r is not None]
    return {"n": n, "accuracy": (c["tp"] + c["tn"]) / n if n else None,
            "balanced_accuracy": float(np.mean(rates)) if rates else None,
            "tpr": tpr, "tnr": tnr, "confusion": c}


# ---------------------------------------------------------------------------------------------
# Per-trial inputs and baselines

@dataclass
class EvalTrial:
    trial_id: str
    path: Path
    label: TrialLabel | None
    n_state_times: int
    t_end_s: float | None
    llb: dict[str, LLBTrial] = field(default_factory=dict)
    """LLBs per taxonomy profile (missing when the taxonomy failed)."""
    error: str | None = None
    baselines: dict[str, bool | None] = field(default_factory=dict)


def original_rule_verdict(trial_dir: Path) -> bool | None:
    """All four HLBs = 1 in the original's output: ``rcbht_octave/result.json``
    (``verdict_success_all4``; an oracle error counts as failure), else ``hlBehaviors.txt``."""
    res = trial_dir / "rcbht_octave" / "result.json"
    if res.is_file():
        d = json.loads(res.read_text())
        if d.get("status") != "ok":
            return False
        return bool(d.get("verdict_success_all4"))
    for sub in ("rcbht_octave", "rcbht_original"):
        f = trial_dir / sub / "hlBehaviors" / "hlBehaviors.txt"
        if f.is_file():
            vals = f.read_text().split()
            return len(vals) == 4 and all(float(v) == 1.0 for v in vals)
    return None


def _state_count(trial_dir: Path) -> int:
    from rcbht.trial import STATE_FILES, TrialFormatError, read_state_times

    for name in STATE_FILES["R"]:
        p = trial_dir / name
        if p.is_file():
            try:
                return len(read_state_times(p)[0])
            except (TrialFormatError, ValueError):
                return 0
    return 0


def load_trial(trial_dir: Path, label: TrialLabel | None, taxonomy_profiles: Sequence[str],
               llb_source: str) -> EvalTrial:
    """Read one trial, run the taxonomy once per needed profile, compute the baselines."""
    from rcbht.hlb import high_level_behaviours
    from rcbht.prcbht import to_llb_trial
    from rcbht.profiles import get_profile
    from rcbht.trial import read_trial, state_vector

    t = EvalTrial(trial_dir.name, trial_dir, label, _state_count(trial_dir), None)
    try:
        trial = None if llb_source == "octave" else read_trial(trial_dir)
        for prof in taxonomy_profiles:
            src = trial_dir if trial is None else trial
            t.llb[prof] = to_llb_trial(src, prof, llb_source)
        t.t_end_s = next(iter(t.llb.values())).t_end_s if t.llb else None
    except Exception as exc:  # noqa: BLE001 - any defect of one trial makes it a failure verdict
        t.error = f"{type(exc).__name__}: {exc}"
    b = t.baselines
    b["state_file_four_times"] = t.n_state_times == 4
    b["state_file_at_least_four"] = t.n_state_times >= 4
    b["original_rule"] = original_rule_verdict(trial_dir)
    our = None
    base = t.llb.get("rcbht-2016")
    if base is not None:
        try:
            sd = state_vector(base.state_times_s or (0.0,), base.t_end_s)
            res = high_level_behaviours([base.llbs[a] for a in base.llbs], sd,
                                        get_profile("rcbht-2016").hlb)
            our = res.success
        except Exception:  # noqa: BLE001 - the original errors here too (E-33)
            our = False
    elif t.error is not None:
        our = False
    b["our_rule"] = our
    b["longer_than_20s"] = (None if t.t_end_s is None else t.t_end_s > LONG_RECORDING_S)
    return t


# ---------------------------------------------------------------------------------------------
# Protocol

def pick_training(trials: Sequence[EvalTrial], n_successes: int | None, n_failures: int,
                  source: str | None = None) -> list[EvalTrial]:
    """The deterministic training subset (see module docstring); ``source`` takes the
    successes only from that manifest source (e.g. ``SIM_HIRO_ONE_SA_SUCCESS``)."""
    labelled = [t for t in trials if t.label is not None and t.error is None]
    succ = sorted((t for t in labelled if t.label.success
                   and (source is None or t.label.source == source)), key=lambda t: t.trial_id)
    if n_successes is not None:
        succ = [t for t in succ if t.n_state_times == 4][:n_successes]
    fail = sorted((t for t in labelled if not t.label.success),
                  key=lambda t: hashlib.sha1(t.trial_id.encode()).hexdigest())[:n_failures]
    unlabelled = [t for t in trials if t.label is None and t.error is None]
    return succ + fail + (unlabelled if n_successes is None else [])


@dataclass
class EvaluationReport:
    train: list[str]
    test: list[EvalTrial]
    methods: dict[str, dict[str, Any]]
    """method -> {"verdicts": {trial: bool}, "overall": metrics, "per_source": {...},
    "misleading": metrics, "failed_state_agreement": ...}"""
    models: dict[str, dict] = field(default_factory=dict)
    """profile -> thresholds, settings summary, cv choice."""

    def to_json(self) -> dict:
        return {"train": self.train, "test": [t.trial_id for t in self.test],
                "errors": {t.trial_id: t.error for t in self.test if t.error},
                "models": self.models,
                "methods": {m: {k: v for k, v in d.items()} for m, d in self.methods.items()}}


def _summarise(test: Sequence[EvalTrial], verdicts: Mapping[str, bool | None],
               failed: Mapping[str, str | None] | None = None) -> dict[str, Any]:
    have = [t for t in test if verdicts.get(t.trial_id) is not None and t.label is not None]
    out: dict[str, Any] = {"available": len(have)}
    yt = [t.label.success for t in have]
    yp = [bool(verdicts[t.trial_id]) for t in have]
    out["overall"] = metrics(yt, yp)
    sources = sorted({t.label.source for t in have})
    out["per_source"] = {s: metrics([t.label.success for t in have if t.label.source == s],
                                    [bool(verdicts[t.trial_id]) for t in have
                                     if t.label.source == s]) for s in sources}
    mis = [t for t in have if (t.label.success and t.n_state_times < 4)
           or (not t.label.success and t.n_state_times >= 4)]
    out["misleading"] = metrics([t.label.success for t in mis],
                                [bool(verdicts[t.trial_id]) for t in mis])
    if failed is not None:
        judged = [t for t in have if not t.label.success and t.label.failed_state
                  and not verdicts[t.trial_id]]
        agree = sum(1 for t in judged if failed.get(t.trial_id) == t.label.failed_state)
        out["failed_state_agreement"] = {"n": len(judged), "agree": agree}
    return out


def evaluate(train_dirs: Sequence[Path], test_dirs: Sequence[Path], labels: Mapping[str,
             TrialLabel], profiles: Sequence[str], n_train_successes: int | None = 7,
             n_train_failures: int = 0, llb_source: str = "taxonomy",
             train_source: str | None = None, diagnose: bool = True,
             progress: Callable[[Iterable], Iterable] = lambda x: x) -> EvaluationReport:
    """Fit each profile on the training subset, judge the rest of the test folders."""
    from rcbht.prcbht import PRCBHT
    from rcbht.prcbht_settings import get_settings

    tax_profiles = sorted({get_settings(p).taxonomy_profile for p in profiles} | {"rcbht-2016"})
    cache: dict[Path, EvalTrial] = {}

    def load(d: Path) -> EvalTrial:
        key = d.resolve()
        if key not in cache:
            cache[key] = load_trial(d, labels.get(d.name), tax_profiles, llb_source)
        return cache[key]

    all_dirs = list(dict.fromkeys([*train_dirs, *test_dirs]))
    for d in progress(all_dirs):
        load(d)
    train = pick_training([load(d) for d in train_dirs], n_train_successes, n_train_failures,
                          train_source)
    if not any(t.label is None or t.label.success for t in train):
        raise EvaluationError("no successful training trial in the --train folders")
    train_ids = {t.trial_id for t in train}
    test = [load(d) for d in test_dirs if load(d).trial_id not in train_ids]
    unlabelled = [t.trial_id for t in test if t.label is None]
    if unlabelled:
        raise EvaluationError(f"no label for test trial {unlabelled[0]} (give --labels "
                              "manifest.csv with columns trial_id,label)")
    if not test:
        raise EvaluationError("no test trial left after removing the training trials")
    methods: dict[str, dict[str, Any]] = {}
    models: dict[str, dict] = {}
    for prof in profiles:
        tp = get_settings(prof).taxonomy_profile
        model = PRCBHT(prof, llb_source=llb_source)
        y = [t.label.success if t.label else True for t in train]
        try:
            model.fit([t.llb[tp] for t in train], y)
        except TrainingError as exc:
            if prof != "cv":
                raise
            models[prof] = {"skipped": str(exc)}
            continue
        models[prof] = {"thresholds": model.thresholds_,
                        "settings": model.settings_.to_json(),
                        "cv_chosen": (model.cv_results_ or {}).get("chosen"),
                        "cv_score": (model.cv_results_ or {}).get("best_score")}
        verdicts: dict[str, bool | None] = {}
        failed: dict[str, str | None] = {}
        for t in test:
            if t.error is not None or tp not in t.llb:
                verdicts[t.trial_id], failed[t.trial_id] = False, None
                continue
            out = model.predict(t.llb[tp])
            verdicts[t.trial_id] = out["verdict"] == "success"
            failed[t.trial_id] = out["failed_state"]
        methods[f"pRCBHT {prof}"] = {"verdicts": verdicts, **_summarise(test, verdicts, failed)}
        if diagnose:
            succ = [t.llb[tp] for t in test if t.label.success and tp in t.llb]
            if succ:
                models[prof]["diagnosis_test_successes"] = key_llb_diagnosis(model, succ)
    for name in BASELINES:
        verdicts = {t.trial_id: t.baselines.get(name) for t in test}
        methods[name] = {"verdicts": verdicts, "warning_only": name in WARNING_ONLY,
                         **_summarise(test, verdicts)}
    return EvaluationReport(sorted(train_ids), test, methods, models)


# ---------------------------------------------------------------------------------------------
# Reports

def _f(v: float | None) -> str:
    return "–" if v is None else f"{v:.3f}"


def report_markdown(report: EvaluationReport) -> str:
    n_test = len(report.test)
    src = sorted({t.label.source for t in report.test if t.label})
    lines = [f"Training trials: {len(report.train)}; test trials: {n_test} "
             f"({', '.join(src)}); read/taxonomy errors (judged failure): "
             f"{sum(1 for t in report.test if t.error)}", ""]
    if report.models:
        lines += ["| profile | θ Rotation | θ Snap | θ Mating | setting |", "|---|---|---|---|---|"]
        for prof, m in report.models.items():
            if "skipped" in m:
                lines.append(f"| {prof} | – | – | – | skipped: {m['skipped']} |")
                continue
            th = m["thresholds"]
            s = m["settings"]
            desc = (f"filter {s['filter']}, keys {s['key_table']}, L {s['window']}, "
                    f"{s['statistic']}, {s['align']}, tables {s['tables']}")
            if m.get("cv_score") is not None:
                desc += f" (cv balanced acc. {m['cv_score']:.3f})"
            lines.append(f"| {prof} | {th['Rotation']:.3f} | {th['Snap']:.3f} | "
                         f"{th['Mating']:.3f} | {desc} |")
        lines.append("")
    lines += ["| method | n | accuracy | balanced acc. | success recall | failure recall | "
              "TP/FN/TN/FP | misleading-state-count subset: n, acc. | failed state agrees |",
              "|---|---|---|---|---|---|---|---|---|"]
    for name, m in report.methods.items():
        o, mis = m["overall"], m["misleading"]
        c = o["confusion"]
        fsa = m.get("failed_state_agreement")
        fs = "–" if not fsa else f"{fsa['agree']}/{fsa['n']}"
        label = name + (" (warning only)" if m.get("warning_only") else "")
        lines.append(f"| {label} | {o['n']} | {_f(o['accuracy'])} | "
                     f"{_f(o['balanced_accuracy'])} | {_f(o['tpr'])} | {_f(o['tnr'])} | "
                     f"{c['tp']}/{c['fn']}/{c['tn']}/{c['fp']} | {mis['n']}, "
                     f"{_f(mis['accuracy'])} | {fs} |")
    lines += ["", "Per source (accuracy; balanced accuracy where both classes occur):", "",
              "| method | " + " | ".join(src) + " |", "|---|" + "---|" * len(src)]
    for name, m in report.methods.items():
        cells = []
        for s in src:
            ps = m["per_source"].get(s)
            if not ps:
                cells.append("–")
                continue
            cells.append(f"{_f(ps['accuracy'])} (n={ps['n']})")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    for prof, m in report.models.items():
        if m.get("diagnosis_test_successes"):
            lines += ["", diagnosis_markdown(m["diagnosis_test_successes"],
                                             f"What limits {prof} on the test successes")]
    return "\n".join(lines) + "\n"


def plot_confusion(report: EvaluationReport, path: Path) -> Path:
    """One confusion-matrix panel per method (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [n for n, m in report.methods.items() if m["overall"]["n"]]
    cols = min(4, len(names))
    rows = int(np.ceil(len(names) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 3.0 * rows), squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for ax, name in zip(axes.flat, names, strict=False):
        c = report.methods[name]["overall"]["confusion"]
        mat = np.array([[c["tp"], c["fn"]], [c["fp"], c["tn"]]])
        ax.axis("on")
        ax.imshow(mat, cmap="Blues")
        for (i, j), v in np.ndenumerate(mat):
            ax.text(j, i, str(v), ha="center", va="center", fontsize=12)
        ax.set_xticks([0, 1], ["pred. success", "pred. failure"], fontsize=7)
        ax.set_yticks([0, 1], ["success", "failure"], fontsize=7)
        ba = report.methods[name]["overall"]["balanced_accuracy"]
        ax.set_title(f"{name}\nbal. acc. {_f(ba)}", fontsize=8)
    fig.tight_layout()
    return save_figure_atomic(fig, path, 110)


# ---------------------------------------------------------------------------------------------
# What limits the verdicts: per state, axis and key LLB

def key_llb_diagnosis(model, llb_trials: Sequence[LLBTrial]) -> dict[str, Any]:
    """For the trials a fitted :class:`rcbht.prcbht.PRCBHT` judges, per state: how often it is
    the failed state, and per axis the mean key-LLB factor over the state's transitional window
    (key belief; AL+FX for AF; the running-max CT factor of the code's keys), split into
    trials that pass and fail that state. The axis with the lowest factor among the failing
    trials is what limits the state."""
    from rcbht.hlb_belief import KEY_TABLES, key_factor, running_max_factor
    from rcbht.state_llbs import AXES, PROB_LLBS, STATES

    s = model.settings_
    keys = KEY_TABLES[s.key_table]
    acc: dict[str, dict[str, dict[str, list[float]]]] = {
        st: {"pass": {a: [] for a in AXES}, "fail": {a: [] for a in AXES}} for st in STATES}
    failed_at: dict[str, int] = {st: 0 for st in STATES}
    unreached: dict[str, int] = {st: 0 for st in STATES}
    for t in llb_trials:
        tr = model.trace(t)
        v = model.judge(tr)
        if v["failed_state"]:
            failed_at[v["failed_state"]] += 1
        for st in STATES:
            b = v["beliefs"][st]
            if b["status"] == "unreached":
                unreached[st] += 1
                continue
            bel, valid = tr.llb_beliefs[st]
            w = slice(max(0, len(bel) - s.window), None)
            group = "pass" if b["passed"] else "fail"
            for ai, axis in enumerate(AXES):
                key = keys[st][ai]
                if key is None:
                    continue
                if key == "CT" and s.ct_running_max:
                    f = running_max_factor(bel[:, ai, PROB_LLBS.index("CT")], valid[:, ai])
                else:
                    f = key_factor(bel[:, ai], key)
                ok = valid[w, ai]
                if ok.any():
                    acc[st][group][axis].append(float(f[w][ok].mean()))
    out: dict[str, Any] = {"key_table": s.key_table, "n_trials": len(llb_trials),
                           "failed_state": failed_at, "unreached": unreached, "states": {}}
    for st in STATES:
        rows = {}
        for axis in AXES:
            if keys[st][AXES.index(axis)] is None:
                continue
            p, f = acc[st]["pass"][axis], acc[st]["fail"][axis]
            rows[axis] = {"key": keys[st][AXES.index(axis)],
                          "pass_mean": float(np.mean(p)) if p else None, "n_pass": len(p),
                          "fail_mean": float(np.mean(f)) if f else None, "n_fail": len(f)}
        limiting = [a for a in rows if rows[a]["fail_mean"] is not None]
        out["states"][st] = {"axes": rows, "limiting_axis": min(
            limiting, key=lambda a: rows[a]["fail_mean"]) if limiting else None}
    return out


def diagnosis_markdown(diag: Mapping[str, Any], title: str) -> str:
    lines = [f"{title} ({diag['n_trials']} trials; keys {diag['key_table']}): failed state "
             + ", ".join(f"{k} {v}" for k, v in diag["failed_state"].items())
             + "; unreached " + ", ".join(f"{k} {v}" for k, v in diag["unreached"].items()),
             "", "| state | axis (key) | mean key factor in window: passing | failing | "
             "limiting |", "|---|---|---|---|---|"]
    for st, d in diag["states"].items():
        for axis, r in d["axes"].items():
            lim = "**yes**" if axis == d["limiting_axis"] else ""
            lines.append(f"| {st} | {axis} ({r['key']}) | {_f(r['pass_mean'])} (n={r['n_pass']})"
                         f" | {_f(r['fail_mean'])} (n={r['n_fail']}) | {lim} |")
    return "\n".join(lines) + "\n"
