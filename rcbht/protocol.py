"""Leak-controlled evaluation protocol of the SnapVerifier (`rcbht evaluate --protocol`).

(a) nested cross-validation inside each shared split: outer folds grouped so that a trial, its
    aliases and its near-duplicate runs never straddle train and test; the verifier's own
    model selection and calibration run inside each outer training fold (inner grouped CV);
(b) cross-domain: fit on all of one split, test on the other;
(c) leak controls, each reported: without the state-file feature group; with every recording
    cut at the end of its capped Mating window before the taxonomy runs; every trial truncated
    to the same length (the split's shortest recording); and a "recording length only" model;
(d) our own sweeps, when a folder of simulated trials with a manifest is given.

Beside the verifier, measured in the same run on the same trials: the state-file baselines
("four times", "at least four times"), the original code's rule verdict (Octave oracle), our
rule verdict (taxonomy HLBs), the pRCBHT (when `rcbht.prcbht` is available), and, as a warning
only, "recording longer than 20 s".

Trials that cannot be read or analysed (e.g. a corrupted wrench file) stay in the test sets and
count as predicted failure (P(success)=0) for every taxonomy-based method.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from rcbht.features import FeatureExtractor, TaxonomyMatrices, feature_names
from rcbht.verifier import SnapVerifier, parse_label
from rcbht.writers import save_figure_atomic, write_atomic

SPLITS = ("hiro_sim", "real_hiro")
VARIANTS = ("full", "no_state_features", "mating_cut", "equal_length")
OPTIONAL_VARIANTS = ("prcbht_features",)  # verifier + the pRCBHT feature group (slow)
FAILED_STATE_MAP = {"1 Approach": "Rotation", "2 Rotation": "Rotation",
                    "3 Insertion(Snap)": "Snap"}


@dataclass
class TrialRecord:
    """One manifest row, with what the protocol needs."""

    trial_id: str
    split: str
    source: str
    label: int
    path: Path
    t_last: float
    n_state_times: int
    failed_state: str | None
    aliases: tuple[str, ...] = ()
    source_path: str = ""
    duplicate_of: str = ""
    deviation: tuple[str, str, str] = ("", "", "")
    wrench_sha1: str = ""
    original_all4: bool | None = None
    group: int = -1


def shared_data_root(explicit: str | os.PathLike | None = None) -> Path:
    """`$SNAPSENSE_SHARED/data`, or `<repo>/../shared/data`."""
    if explicit:
        root = Path(explicit)
        return root / "data" if (root / "data").is_dir() else root
    env = os.environ.get("SNAPSENSE_SHARED")
    base = Path(env) if env else Path(__file__).resolve().parents[1].parent / "shared"
    return base / "data"


def load_manifest(manifest: Path, split: str) -> list[TrialRecord]:
    """Trial records of a manifest (label, source, aliases, duplicate_of ... columns)."""
    rows = []
    with manifest.open(newline="") as handle:
        for r in csv.DictReader(handle):
            folder = manifest.parent / r["trial_id"]
            original = None
            result = folder / "rcbht_octave" / "result.json"
            if result.is_file():
                res = json.loads(result.read_text())
                original = bool(res.get("verdict_success_all4")) if res.get("status") == "ok" \
                    else False
            aliases = tuple(a.split("@")[0] for a in r.get("aliases", "").split(";") if a)
            rows.append(TrialRecord(
                trial_id=r["trial_id"], split=split, source=r.get("source", ""),
                label=parse_label(r["label"]), path=folder,
                t_last=float(r["t_last"]) if r.get("t_last") else math.nan,
                n_state_times=int(r["n_state_times"]) if r.get("n_state_times") else 0,
                failed_state=FAILED_STATE_MAP.get(r.get("failed_state", "")),
                aliases=aliases, source_path=r.get("source_path", ""),
                duplicate_of=r.get("duplicate_of", ""),
                deviation=(r.get("dx", ""), r.get("dy", ""), r.get("dyaw", "")),
                wrench_sha1=r.get("wrench_sha1", ""), original_all4=original,
            ))
    assign_groups(rows)
    return rows


def _last_time(wrench: Path) -> float:
    with wrench.open("rb") as fh:
        fh.seek(0, os.SEEK_END)
        fh.seek(max(fh.tell() - 4096, 0))
        lines = [ln for ln in fh.read().splitlines() if ln.strip()]
    return float(lines[-1].split()[0])


def load_sweep(folder: Path) -> list[TrialRecord]:
    """(d) our own simulated trials: a `snapsense sweep` folder (labels.csv: trial_id,label
    from the simulator's ground truth; manifest.csv: failed_state, deviations)."""
    from rcbht.trial import STATE_FILES, WRENCH_FILES, read_state_times

    folder = Path(folder)
    labels_csv = folder / "labels.csv"
    if not labels_csv.is_file():
        raise FileNotFoundError(f"{labels_csv}: no labels.csv (a snapsense sweep folder?)")
    extra: dict[str, dict] = {}
    if (folder / "manifest.csv").is_file():
        with (folder / "manifest.csv").open(newline="") as handle:
            extra = {r["trial_id"]: r for r in csv.DictReader(handle)}
    rows = []
    with labels_csv.open(newline="") as handle:
        for r in csv.DictReader(handle):
            tdir = folder / r["trial_id"]
            wrench = next((tdir / n for n in WRENCH_FILES["R"] if (tdir / n).is_file()), None)
            state = next((tdir / n for n in STATE_FILES["R"] if (tdir / n).is_file()), None)
            if wrench is None:
                continue
            n_times = len(read_state_times(state)[0]) if state is not None else 0
            e = extra.get(r["trial_id"], {})
            fs = e.get("failed_state", "") or ""
            rows.append(TrialRecord(
                trial_id=r["trial_id"], split=f"sweep:{folder.name}", source="snapsense sweep",
                label=parse_label(r["label"]), path=tdir, t_last=_last_time(wrench),
                n_state_times=n_times,
                failed_state=fs if fs in ("Rotation", "Snap", "Mating") else
                FAILED_STATE_MAP.get(fs),
                deviation=(e.get("dx_m", ""), e.get("dy_m", ""), e.get("dyaw_rad", "")),
            ))
    assign_groups(rows)
    return rows


def load_split(data_root: Path, split: str) -> list[TrialRecord]:
    return load_manifest(Path(data_root) / split / "manifest.csv", split)


def assign_groups(rows: list[TrialRecord]) -> None:
    """Union-find groups: same wrench file, duplicate_of, an alias naming another trial's
    folder (or sharing a folder name), or the same encoded deviation (dx, dy, dyaw) within a
    source — near-duplicate runs of one deviation."""
    parent = list(range(len(rows)))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    def union(i: int, j: int) -> None:
        a, b = find(i), find(j)
        if a != b:
            parent[max(a, b)] = min(a, b)

    keys: dict[tuple, int] = {}

    def link(key: tuple, i: int) -> None:
        if key in keys:
            union(keys[key], i)
        else:
            keys[key] = i

    for i, r in enumerate(rows):
        link(("id", r.trial_id), i)
        if r.wrench_sha1:
            link(("sha", r.wrench_sha1), i)
        if r.duplicate_of:
            link(("id", r.duplicate_of), i)
        for name in (r.source_path, *r.aliases):
            if name:
                link(("name", name.rstrip("/").split("/")[-1]), i)
        if any(r.deviation):
            link(("dev", r.source, *r.deviation), i)
    roots = {find(i) for i in range(len(rows))}
    index = {root: k for k, root in enumerate(sorted(roots))}
    for i, r in enumerate(rows):
        r.group = index[find(i)]


# ---- features per variant ------------------------------------------------------------------


def _read_state_times(folder: Path) -> list[float]:
    from rcbht.trial import STATE_FILES, read_state_times

    for name in STATE_FILES["R"]:
        if (folder / name).is_file():
            return list(read_state_times(folder / name)[0])
    raise FileNotFoundError(f"{folder}: no R_State.dat or State.dat")


def cut_time_for(variant: str, state_times: Sequence[float], t_last: float,
                 extractor: FeatureExtractor, equal_length_s: float | None) -> float:
    """Where the recording is cut before the taxonomy runs, for one leak-control variant."""
    if variant == "mating_cut":
        stub = TaxonomyMatrices({}, {}, {}, np.asarray(state_times, float), t_last)
        return min(extractor.cut_time_s(stub), t_last)
    if variant == "equal_length" and equal_length_s is not None:
        return min(equal_length_s, t_last)
    return t_last


class MatrixSource:
    """Where taxonomy matrices come from: "taxonomy" (our `analyze`) or "oracle" (dumps)."""

    def __init__(self, kind: str = "taxonomy", profile: str | None = None) -> None:
        if kind not in ("taxonomy", "oracle"):
            raise ValueError(f"matrix source {kind!r}: expected taxonomy or oracle")
        self.kind = kind
        self.profile = profile
        self.verdicts: dict[tuple[str, float], bool | None] = {}

    def matrices(self, record: TrialRecord, cut_s: float) -> TaxonomyMatrices:
        if self.kind == "oracle":
            from rcbht.oracle_matrices import load_oracle_matrices

            base = load_oracle_matrices(record.path, t_end_s=record.t_last)
            times = _read_state_times(record.path)
            return replace(base, state_times_s=np.asarray(times, float), t_end_s=cut_s)
        from rcbht.features import matrices_from_taxonomy
        from rcbht.taxonomy import analyze
        from rcbht.trial import read_trial

        trial = read_trial(record.path)
        if cut_s < trial.t_end_s:
            keep = trial.time_s <= cut_s + 1e-9
            trial = replace(trial, time_s=trial.time_s[keep], wrench=trial.wrench[keep])
        tax = analyze(trial, self.profile) if self.profile else analyze(trial)
        verdict = getattr(tax, "verdict", None)
        self.verdicts[(record.trial_id, cut_s)] = (
            None if verdict is None else str(verdict).lower() in ("success", "true", "1"))
        return matrices_from_taxonomy(tax, trial.state_times_s, trial.t_end_s, trial.name)


@dataclass
class VariantFeatures:
    """Prefix feature matrices (n = 2, 3, 4 states) of a list of records; NaN rows = error."""

    prefix: dict[int, np.ndarray]
    ok: np.ndarray
    errors: dict[str, str] = field(default_factory=dict)
    lengths_s: np.ndarray | None = None
    llb_trials: list = field(default_factory=list)  # rcbht.state_llbs.LLBTrial or None
    matrices: list = field(default_factory=list)  # TaxonomyMatrices or None


def compute_features(records: Sequence[TrialRecord], variant: str, source: MatrixSource,
                     extractor: FeatureExtractor, equal_length_s: float | None = None,
                     progress: bool = False) -> VariantFeatures:
    n_feat = len(feature_names())
    prefix = {n: np.full((len(records), n_feat), np.nan) for n in (2, 3, 4)}
    ok = np.zeros(len(records), dtype=bool)
    lengths = np.zeros(len(records))
    errors: dict[str, str] = {}
    llb_trials: list = []
    mats: list = []
    iterator: Sequence = records
    if progress:
        from tqdm import tqdm

        iterator = tqdm(records, desc=f"features[{variant}]", leave=False)
    for i, rec in enumerate(iterator):
        try:
            times = _read_state_times(rec.path)
            cut = cut_time_for(variant, times, rec.t_last, extractor, equal_length_s)
            lengths[i] = cut
            m = source.matrices(rec, cut)
            for n in (2, 3, 4):
                prefix[n][i] = extractor.transform_states(m, n)
            ok[i] = True
            llb_trials.append(_llb_trial(m, times, cut))
            mats.append(replace(m, state_times_s=np.asarray(times, float), t_end_s=cut,
                                name=rec.trial_id))
        except Exception as exc:  # noqa: BLE001 - any defect makes this trial unverifiable
            errors[rec.trial_id] = f"{type(exc).__name__}: {exc}".splitlines()[0]
            llb_trials.append(None)
            mats.append(None)
    return VariantFeatures(prefix, ok, errors, lengths, llb_trials, mats)


def _llb_trial(m: TaxonomyMatrices, times: Sequence[float], t_end: float):
    """The same LLBs as the pRCBHT's input type (so both models see identical taxonomies)."""
    try:
        from rcbht.state_llbs import LLBTrial
    except ImportError:
        return None
    return LLBTrial(m.name, {a: np.asarray(v, float) for a, v in m.llbs.items()},
                    tuple(float(v) for v in times), float(t_end))


# ---- metrics -------------------------------------------------------------------------------


def binary_metrics(y: np.ndarray, pred: np.ndarray, proba: np.ndarray | None = None) -> dict:
    """Accuracy, balanced accuracy, Brier (if probabilities), confusion (positive=success)."""
    y = np.asarray(y, int)
    pred = np.asarray(pred, int)
    tp = int(((y == 1) & (pred == 1)).sum())
    fn = int(((y == 1) & (pred == 0)).sum())
    tn = int(((y == 0) & (pred == 0)).sum())
    fp = int(((y == 0) & (pred == 1)).sum())
    rates = []
    if tp + fn:
        rates.append(tp / (tp + fn))
    if tn + fp:
        rates.append(tn / (tn + fp))
    out = {
        "n": int(len(y)), "accuracy": float((tp + tn) / len(y)) if len(y) else math.nan,
        "balanced_accuracy": float(np.mean(rates)) if rates else math.nan,
        "tpr": tp / (tp + fn) if tp + fn else None, "tnr": tn / (tn + fp) if tn + fp else None,
        "confusion": {"tp": tp, "fn": fn, "tn": tn, "fp": fp},
    }
    if proba is not None:
        out["brier"] = float(np.mean((np.asarray(proba, float) - y) ** 2))
    return out


def _per_source(records, y, pred, proba) -> dict:
    out = {}
    for src in sorted({r.source for r in records}):
        idx = np.array([r.source == src for r in records])
        out[src] = binary_metrics(y[idx], pred[idx], None if proba is None else proba[idx])
    return out


def session_of(trial_id: str) -> str:
    """Recording session from the folder name: its date (YYYYMMDD), else 'undated'."""
    import re

    m = re.search(r"(20\d{6})", trial_id)
    return m.group(1) if m else "undated"


def summarise(records, pred, proba=None) -> dict:
    y = np.array([r.label for r in records])
    pred = np.asarray(pred, int)
    proba = None if proba is None else np.asarray(proba, float)
    res = binary_metrics(y, pred, proba)
    res["per_source"] = _per_source(records, y, pred, proba)
    # Sessions that hold both classes: a verdict that only recognises the recording session
    # (real_hiro: 2012 successes vs 2016 failures) scores at chance here.
    sessions = np.array([session_of(r.trial_id) for r in records])
    mixed = [s for s in np.unique(sessions) if len(np.unique(y[sessions == s])) == 2]
    if mixed:
        idx = np.isin(sessions, mixed)
        res["mixed_sessions"] = {"sessions": mixed, **binary_metrics(
            y[idx], pred[idx], None if proba is None else proba[idx])}
    return res


# ---- methods -------------------------------------------------------------------------------


def baseline_predictions(records: Sequence[TrialRecord]) -> dict[str, np.ndarray]:
    """Rules that need no training (state file, original rule, recording length)."""
    out = {
        "baseline: state file has 4 times": np.array([r.n_state_times == 4 for r in records]),
        "baseline: state file has >= 4 times": np.array([r.n_state_times >= 4 for r in records]),
        "baseline: original rule (all 4 HLBs, Octave)": np.array(
            [bool(r.original_all4) for r in records]),
        "warning: recording longer than 20 s": np.array([r.t_last > 20.0 for r in records]),
    }
    return {k: v.astype(int) for k, v in out.items()}


def outer_splits(records: Sequence[TrialRecord], n_splits: int, seed: int):
    """Grouped, stratified outer folds (a group never straddles train and test)."""
    from sklearn.model_selection import StratifiedGroupKFold

    y = np.array([r.label for r in records])
    g = np.array([r.group for r in records])
    k = min(n_splits, *(len(np.unique(g[y == c])) for c in (0, 1)))
    return list(StratifiedGroupKFold(n_splits=k, shuffle=True, random_state=seed).split(
        np.zeros(len(y)), y, g))


def _fit_predict_verifier(params: Mapping, feats: VariantFeatures, y, groups, train, test,
                          failed_states: Sequence[str | None]):
    """Fit a SnapVerifier (and its failed-state head, from the training failures' known
    failed states) on the readable training trials; for the test trials: P(success), the
    per-state beliefs, the cut and the failed state each one is given."""
    tr = np.array([i for i in train if feats.ok[i]])
    verifier = SnapVerifier(**params)
    verifier.fit_features({n: feats.prefix[n][tr] for n in (2, 3, 4)}, y[tr], groups[tr],
                          failed_states=[failed_states[i] for i in tr])
    proba = np.zeros(len(test))
    beliefs = np.zeros((len(test), 3))
    named: list[str | None] = ["Rotation"] * len(test)  # unreadable: stopped before Snap
    okt = feats.ok[test]
    if okt.any():
        X = feats.prefix[4][test][okt]
        proba[okt] = verifier.predict_proba_features(X)[:, 1]
        beliefs[okt] = verifier.state_beliefs_features(
            {n: feats.prefix[n][test][okt] for n in (2, 3, 4)})
        names = verifier.failed_states_features(
            X, _reached(X), beliefs[okt], proba[okt] >= verifier.threshold_)
        for j, name in zip(np.flatnonzero(okt), names, strict=True):
            named[j] = name
    return proba, beliefs, verifier.threshold_, named


def _fit_predict_with_prcbht(params: Mapping, profile: str, feats: VariantFeatures, y, groups,
                             train, test):
    """As `_fit_predict_verifier`, with the pRCBHT feature group (fitted inside the fold)."""
    tr = [i for i in train if feats.ok[i]]
    verifier = SnapVerifier(**{**params, "prcbht_profile": profile})
    verifier.fit([feats.matrices[i] for i in tr], y[tr], groups[tr])
    proba = np.zeros(len(test))
    beliefs = np.zeros((len(test), 3))
    okt = [j for j, i in enumerate(test) if feats.ok[i]]
    if okt:
        prefix = verifier.prefix_features([feats.matrices[test[j]] for j in okt])
        proba[okt] = verifier.predict_proba_features(prefix[4])[:, 1]
        beliefs[okt] = verifier.state_beliefs_features(prefix)
    return proba, beliefs, verifier.threshold_


def _length_only(lengths, y, train, test) -> np.ndarray:
    from sklearn.linear_model import LogisticRegression

    X = np.log(np.maximum(lengths, 1e-3)).reshape(-1, 1)
    if np.ptp(X[train]) == 0:
        return np.full(len(test), float(np.mean(y[train])))
    lr = LogisticRegression(max_iter=1000).fit(X[train], y[train])
    return lr.predict_proba(X[test])[:, 1]


def _failed_state_accuracy(records, verifier_pred, failed_named) -> dict:
    idx = [i for i, r in enumerate(records)
           if r.label == 0 and r.failed_state is not None and verifier_pred[i] == 0]
    correct = sum(1 for i in idx if failed_named[i] == records[i].failed_state)
    return {"n": len(idx), "correct": correct,
            "accuracy": correct / len(idx) if idx else None}


def _reached(X_full: np.ndarray) -> np.ndarray:
    """Which of Approach, Rotation, Snap, Mating each trial reached (rows of full features)."""
    names = feature_names()
    cols = [names.index(f"{s}.reached") for s in ("Approach", "Rotation", "Snap", "Mating")]
    return np.asarray(X_full)[:, cols] > 0.5


def _name_failed_states(feats: VariantFeatures, beliefs, proba, cuts):
    """The rule's failed state (no learned head): see `SnapVerifier.failed_state_from`."""
    out = []
    reached = _reached(feats.prefix[4])
    for k in range(len(proba)):
        if not feats.ok[k]:
            out.append("Rotation")
            continue
        helper = SnapVerifier(threshold=float(cuts[k]))
        helper.threshold_ = float(cuts[k])
        out.append(helper.failed_state_from(reached[k], beliefs[k], proba[k] >= cuts[k]))
    return out


def _prcbht_available():
    try:
        from rcbht.prcbht import PRCBHT  # noqa: F401
    except Exception:  # noqa: BLE001
        return None
    return PRCBHT


def _prcbht_predict(feats: VariantFeatures, y, train, test,
                    profile: str = "rcbht-2016") -> tuple[np.ndarray, str | None]:
    """A pRCBHT profile trained on the training fold (successes with four state times, as in
    its own protocol; the cv profile also gets the fold's failures), on the same LLBs."""
    PRCBHT = _prcbht_available()
    if PRCBHT is None:
        return np.zeros(len(test), int), "rcbht.prcbht not available"
    try:
        usable = [i for i in train if feats.llb_trials[i] is not None]
        succ = [i for i in usable if y[i] == 1 and len(feats.llb_trials[i].state_times_s) == 4]
        chosen = succ + ([i for i in usable if y[i] == 0] if profile == "cv" else [])
        model = PRCBHT(profile).fit([feats.llb_trials[i] for i in chosen],
                                    ["success" if y[i] else "failure" for i in chosen])
        pred = np.zeros(len(test), int)
        for j, i in enumerate(test):
            if feats.llb_trials[i] is None:
                continue
            pred[j] = int(model.predict(feats.llb_trials[i])["verdict"] == "success")
        return pred, None
    except Exception as exc:  # noqa: BLE001 - the protocol reports it instead of crashing
        return np.zeros(len(test), int), f"{type(exc).__name__}: {exc}".splitlines()[0]


# ---- the protocol --------------------------------------------------------------------------


class ProtocolInputError(ValueError):
    """Bad protocol input (one line, for the CLI), e.g. an --exclude id no split holds."""


@dataclass
class ProtocolConfig:
    outer_folds: int = 5
    seed: int = 0
    source: str = "taxonomy"
    verifier_params: dict = field(default_factory=dict)
    variants: tuple[str, ...] = VARIANTS
    with_prcbht: bool = True
    # pRCBHT profiles measured beside the verifier (all on our rcbht-2016 taxonomy's LLBs);
    # "cv" chooses its setting by an inner CV and costs ~30 s per fold.
    prcbht_profiles: tuple[str, ...] = ("rcbht-2016", "shipped-2012", "cv")
    progress: bool = True
    # trial ids left out of the shared splits (e.g. a label the data README calls doubtful)
    exclude: tuple[str, ...] = ()


def _variant_params(variant: str, base: Mapping) -> dict:
    params = dict(base)
    if variant == "no_state_features":
        params["use_state_features"] = False
    return params


def run_protocol(data_root: Path, config: ProtocolConfig, splits: Sequence[str] = SPLITS,
                 sweeps: Sequence[Path] = ()) -> dict:
    """Run (a)-(d); returns a JSON-able report (see `report_markdown`)."""
    source = MatrixSource(config.source)
    extractor = SnapVerifier(**config.verifier_params)._extractor()
    records = {s: load_split(data_root, s) for s in splits}
    if config.exclude:
        known = {r.trial_id for recs in records.values() for r in recs}
        unknown = [t for t in config.exclude if t not in known]
        if unknown:
            raise ProtocolInputError(f"--exclude: no trial {unknown[0]!r} in "
                                     f"{', '.join(splits)}")
        records = {s: [r for r in recs if r.trial_id not in config.exclude]
                   for s, recs in records.items()}
    for sweep in sweeps:
        records[f"sweep:{Path(sweep).name}"] = load_sweep(Path(sweep))
    report: dict = {"config": {**config.__dict__, "variants": list(config.variants)},
                    "splits": {}, "cross_domain": {}, "errors": {}}
    cache: dict[tuple[str, str], VariantFeatures] = {}

    def feats_for(split: str, variant: str) -> VariantFeatures:
        fv = "full" if variant in ("no_state_features", "prcbht_features") else variant
        key = (split, fv)
        if key not in cache:
            recs = records[split]
            equal = min(r.t_last for r in recs) if fv == "equal_length" else None
            cache[key] = compute_features(recs, fv, source, extractor, equal, config.progress)
            report["errors"].setdefault(split, {}).update(cache[key].errors)
        return cache[key]

    for split, recs in records.items():
        y = np.array([r.label for r in recs])
        groups = np.array([r.group for r in recs])
        if len(np.unique(y)) < 2:  # e.g. a sweep without successes: no CV, only (d) below
            report.setdefault("notes", []).append(
                f"{split}: one class only ({int(y.sum())} successes of {len(y)}); no nested CV,"
                " tested with the model trained on the shared splits")
            continue
        folds = outer_splits(recs, config.outer_folds, config.seed)
        # known failed states of the failures (shared manifests, sweep ground truth) teach the
        # verifier's failed-state head inside each fold
        failed_states = [r.failed_state if r.label == 0 else None for r in recs]
        split_rep: dict = {"n": len(recs), "n_groups": int(len(np.unique(groups))),
                           "equal_length_s": min(r.t_last for r in recs), "variants": {}}
        for variant in config.variants:
            feats = feats_for(split, variant)
            params = _variant_params(variant, config.verifier_params)
            proba = np.zeros(len(recs))
            cuts = np.full(len(recs), 0.5)
            beliefs = np.zeros((len(recs), 3))
            length_p = np.zeros(len(recs))
            prc = {prof: np.zeros(len(recs), int) for prof in config.prcbht_profiles}
            prc_err: dict[str, str] = {}
            named: list[str | None] = [None] * len(recs)
            for train, test in folds:
                if variant == "prcbht_features":
                    p, b, cut = _fit_predict_with_prcbht(
                        params, config.prcbht_profiles[0] if config.prcbht_profiles
                        else "rcbht-2016", feats, y, groups, train, test)
                else:
                    p, b, cut, names = _fit_predict_verifier(params, feats, y, groups, train,
                                                             test, failed_states)
                    for i, name in zip(test, names, strict=True):
                        named[i] = name
                proba[test], beliefs[test], cuts[test] = p, b, cut
                length_p[test] = _length_only(feats.lengths_s, y, train, test)
                if config.with_prcbht and variant == "full":
                    for prof in config.prcbht_profiles:
                        prc[prof][test], err = _prcbht_predict(feats, y, train, test, prof)
                        if err:
                            prc_err[prof] = err
            pred = (proba >= cuts).astype(int)
            if variant == "prcbht_features":
                named = _name_failed_states(feats, beliefs, proba, cuts)
            methods = {
                "SnapVerifier": summarise(recs, pred, proba),
                "recording length only (LR on log length)": summarise(
                    recs, (length_p >= 0.5).astype(int), length_p),
            }
            methods["SnapVerifier"]["failed_state"] = _failed_state_accuracy(recs, pred, named)
            if variant == "full":
                for name, bp in baseline_predictions(recs).items():
                    methods[name] = summarise(recs, bp)
                our = [source.verdicts.get((r.trial_id, r.t_last)) for r in recs]
                if any(v is not None for v in our):
                    methods["baseline: our rule verdict (taxonomy HLBs)"] = summarise(
                        recs, np.array([bool(v) for v in our], int))
                if config.with_prcbht:
                    for prof in config.prcbht_profiles:
                        if prof in prc_err:
                            split_rep.setdefault("prcbht_error", {})[prof] = prc_err[prof]
                        else:
                            methods[f"pRCBHT {prof} (trained in the same folds)"] = summarise(
                                recs, prc[prof])
            split_rep["variants"][variant] = {
                "methods": methods,
                "predictions": {r.trial_id: float(v) for r, v in zip(recs, proba, strict=True)},
            }
        report["splits"][split] = split_rep

    # (b) cross-domain
    if len(splits) == 2:
        for a, b in (splits, splits[::-1]):
            fa, fb = feats_for(a, "full"), feats_for(b, "full")
            ra, rb = records[a], records[b]
            ya = np.array([r.label for r in ra])
            ga = np.array([r.group for r in ra])
            tr = np.flatnonzero(fa.ok)
            v = SnapVerifier(**config.verifier_params).fit_features(
                {n: fa.prefix[n][tr] for n in (2, 3, 4)}, ya[tr], ga[tr])
            proba = np.zeros(len(rb))
            if fb.ok.any():
                proba[fb.ok] = v.predict_proba_features(fb.prefix[4][fb.ok])[:, 1]
            report["cross_domain"][f"{a} -> {b}"] = {
                "SnapVerifier": summarise(rb, (proba >= v.threshold_).astype(int), proba),
                "chosen": v.candidate_,
            }
    # (d) our own sweeps: tested with a verifier trained on every shared trial
    sweep_names = [k for k in records if k.startswith("sweep:")]
    shared = [s for s in splits if s in records]
    if sweep_names and shared:
        parts = [feats_for(s, "full") for s in shared]
        recs_tr = [r for s in shared for r in records[s]]
        prefix = {n: np.vstack([f.prefix[n] for f in parts]) for n in (2, 3, 4)}
        ok = np.concatenate([f.ok for f in parts])
        ytr = np.array([r.label for r in recs_tr])
        gtr = np.array([r.group + 100000 * k for k, s in enumerate(shared)
                        for r in records[s]])
        fstr = [r.failed_state if r.label == 0 else None for r in recs_tr]
        v = SnapVerifier(**config.verifier_params).fit_features(
            {n: prefix[n][ok] for n in (2, 3, 4)}, ytr[ok], gtr[ok],
            failed_states=[f for f, k in zip(fstr, ok, strict=True) if k])
        for name in sweep_names:
            fs, rs = feats_for(name, "full"), records[name]
            proba = np.zeros(len(rs))
            beliefs = np.zeros((len(rs), 3))
            named: list[str | None] = ["Rotation"] * len(rs)
            if fs.ok.any():
                X = fs.prefix[4][fs.ok]
                proba[fs.ok] = v.predict_proba_features(X)[:, 1]
                beliefs[fs.ok] = v.state_beliefs_features(
                    {n: fs.prefix[n][fs.ok] for n in (2, 3, 4)})
                for j, fsn in zip(np.flatnonzero(fs.ok), v.failed_states_features(
                        X, _reached(X), beliefs[fs.ok], proba[fs.ok] >= v.threshold_),
                        strict=True):
                    named[j] = fsn
            pred = (proba >= v.threshold_).astype(int)
            res = summarise(rs, pred, proba)
            res["failed_state"] = _failed_state_accuracy(rs, pred, named)
            report["cross_domain"][f"{' + '.join(shared)} -> {name}"] = {
                "SnapVerifier": res, "chosen": v.candidate_}
    return report


# ---- report --------------------------------------------------------------------------------


def _fmt(v) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    return f"{v:.3f}" if isinstance(v, float) else str(v)


def _row(name: str, m: Mapping) -> str:
    c = m["confusion"]
    return (f"| {name} | {m['n']} | {_fmt(m['balanced_accuracy'])} | {_fmt(m['accuracy'])} | "
            f"{_fmt(m.get('brier'))} | {c['tp']} / {c['fn']} / {c['tn']} / {c['fp']} |")


HEADER = ("| method | n | balanced acc. | accuracy | Brier | TP / FN / TN / FP "
          "(positive = success) |\n|---|---|---|---|---|---|")


def report_markdown(report: Mapping) -> str:
    lines = []
    excluded = report["config"].get("exclude") or ()
    if excluded:
        lines.append(f"Left out (--exclude): {', '.join(excluded)}\n")
    for split, rep in report["splits"].items():
        lines.append(f"#### {split}: protocol (a), grouped nested CV "
                     f"({rep['n']} trials, {rep['n_groups']} groups)\n")
        for variant, vr in rep["variants"].items():
            title = {
                "full": "as recorded (state-file features on)",
                "no_state_features": "leak control: without state-file features",
                "mating_cut": "leak control: recording cut at the end of the capped Mating "
                              "window (taxonomy re-run on the cut recording)",
                "equal_length": f"leak control: every trial truncated to "
                                f"{rep['equal_length_s']:g} s (the split's shortest recording)",
                "prcbht_features": "with the pRCBHT feature group (beliefs and SVL verdicts of "
                                   "the first --prcbht-profiles profile, fitted in each fold)",
            }[variant]
            lines += [f"*{title}*\n", HEADER]
            for name, m in vr["methods"].items():
                lines.append(_row(name, m))
            fs = vr["methods"]["SnapVerifier"].get("failed_state")
            if fs and fs["n"]:
                lines.append(f"\nFailed state named correctly: {fs['correct']}/{fs['n']} "
                             "(failures whose state file shows where they stopped).")
            ms = vr["methods"]["SnapVerifier"].get("mixed_sessions")
            if ms:
                c = ms["confusion"]
                lines.append(
                    f"\nSnapVerifier on the sessions holding both classes "
                    f"({', '.join(ms['sessions'])}; n={ms['n']}): balanced accuracy "
                    f"{_fmt(ms['balanced_accuracy'])}, TP/FN/TN/FP {c['tp']}/{c['fn']}/"
                    f"{c['tn']}/{c['fp']}.")
            per = vr["methods"]["SnapVerifier"]["per_source"]
            lines.append("\nSnapVerifier per source: " + "; ".join(
                f"{s}: acc {_fmt(m['accuracy'])} (n={m['n']})" for s, m in per.items()) + "\n")
        for prof, err in (rep.get("prcbht_error") or {}).items():
            lines.append(f"pRCBHT {prof} not measured: {err}\n")
    if report.get("cross_domain"):
        lines += ["#### protocol (b) cross-domain, and (d) our own sweeps\n", HEADER]
        for name, r in report["cross_domain"].items():
            lines.append(_row(f"SnapVerifier {name} ({r['chosen']})", r["SnapVerifier"]))
        for name, r in report["cross_domain"].items():
            fs = r["SnapVerifier"].get("failed_state")
            if fs and fs["n"]:
                lines.append(f"\n{name}: failed state named correctly {fs['correct']}/{fs['n']}"
                             " (ground truth of the simulator).")
        lines.append("")
    for note in report.get("notes", []):
        lines.append(f"Note: {note}\n")
    errs = {k: v for k, v in report.get("errors", {}).items() if v}
    if errs:
        lines.append("Unverifiable trials (counted as predicted failure): " + "; ".join(
            f"{t}: {e}" for s in errs.values() for t, e in s.items()) + "\n")
    return "\n".join(lines)


def write_plots(report: Mapping, out_dir: Path) -> list[Path]:
    """Per split: reliability diagram of the verifier's outer-fold probabilities (every
    variant) and its confusion matrix (first variant)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for split, rep in report["splits"].items():
        variants = rep["variants"]
        if not variants:
            continue
        fig, (ax, axc) = plt.subplots(1, 2, figsize=(10, 4.2))
        ax.plot([0, 1], [0, 1], "k:", lw=1)
        bins = np.linspace(0, 1, 6)
        for variant, vr in variants.items():
            labels = vr.get("labels")
            if not labels:
                continue
            p = np.array([vr["predictions"][t] for t in labels])
            y = np.array([labels[t] for t in labels])
            idx = np.clip(np.digitize(p, bins) - 1, 0, len(bins) - 2)
            pts = [(p[idx == b].mean(), y[idx == b].mean(), int((idx == b).sum()))
                   for b in range(len(bins) - 1) if (idx == b).any()]
            ax.plot([q[0] for q in pts], [q[1] for q in pts], "o-", label=variant)
        ax.set_xlabel("predicted P(success) (outer-fold)")
        ax.set_ylabel("observed success rate")
        ax.set_xlim(0, 1)
        ax.set_ylim(-0.02, 1.02)
        ax.set_title(f"{split}: calibration, 5 bins")
        ax.legend(fontsize=8)
        first = next(iter(variants))
        m = variants[first]["methods"]["SnapVerifier"]
        c = m["confusion"]
        cm = np.array([[c["tn"], c["fp"]], [c["fn"], c["tp"]]])
        axc.imshow(cm, cmap="Blues")
        for i in range(2):
            for j in range(2):
                axc.text(j, i, str(cm[i, j]), ha="center", va="center", fontsize=14)
        axc.set_xticks([0, 1], ["failure", "success"])
        axc.set_yticks([0, 1], ["failure", "success"])
        axc.set_xlabel("predicted")
        axc.set_ylabel("label")
        axc.set_title(f"{split}: confusion [{first}], n={m['n']}")
        fig.tight_layout()
        path = out_dir / f"verifier_{split.replace(':', '_')}.png"
        paths.append(save_figure_atomic(fig, path, 90))
    return paths


def attach_labels(report: dict, data_root: Path) -> None:
    """Add {trial_id: label} per variant (used by the calibration plot)."""
    for split, rep in report["splits"].items():
        labels = {r.trial_id: r.label for r in load_split(data_root, split)} \
            if not split.startswith("sweep:") else None
        for vr in rep["variants"].values():
            if labels is not None:
                vr["labels"] = {t: labels[t] for t in vr["predictions"]}


def write_json(report: Mapping, path: Path) -> None:
    write_atomic(path, json.dumps(report, indent=1, default=float))
