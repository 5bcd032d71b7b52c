"""SnapVerifier: a calibrated success/failure model over the taxonomy features.

`SnapVerifier(...).fit(trials, labels)` selects, by grouped cross-validation inside the training
data, between an L2-regularised logistic regression and gradient-boosted trees (scikit-learn),
calibrates the chosen model's score with Platt scaling fitted on out-of-fold scores, and refits
it on all trials. A failed-state head (per-state prefix models, trained on the features of the
states up to Rotation, Snap, Mating) gives the per-state success belief and names the failed
state; given failed-state labels at fit time, a class-balanced multinomial logistic
regression (temperature-calibrated, masked to the states the trial reached) names it instead.
`save`/`load` write plain JSON holding every learned number; predictions are always made
from those numbers (the same code path before and after a round trip), so a loaded model gives
bit-identical probabilities.

Inputs: a trial is a `rcbht.features.TaxonomyMatrices`, or a `rcbht.trial.Trial` (the taxonomy
is then computed with `rcbht.taxonomy.analyze`), or a trial folder path.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rcbht.features import (
    DEFAULT_CAPS_S,
    STATES,
    FeatureExtractor,
    TaxonomyMatrices,
    feature_group,
    feature_names,
    feature_state,
)
from rcbht.writers import write_atomic

FORMAT_NAME = "snapsense.rcbht.SnapVerifier"
FORMAT_VERSION = 3
# 1: no learned failed-state head (the rule names the state); 2: Platt calibration only;
# 3: the calibration may also be an isotonic map
READABLE_VERSIONS = (1, 2, 3)
CALIBRATIONS: tuple[str, ...] = ("platt", "isotonic", "auto")
VERIFIED_STATES: tuple[str, ...] = ("Rotation", "Snap", "Mating")


class ModelFormatError(ValueError):
    """A model file that is not a SnapVerifier file of a supported version (one-line message)."""


def _single_thread():
    """BLAS/OpenMP limited to one thread: these problems are tiny, and on a busy machine
    multi-threaded BLAS spins (10x slower measured on 2 shared cores)."""
    global _CONTROLLER
    if _CONTROLLER is None:  # scanning the loaded libraries is slow: do it once
        from threadpoolctl import ThreadpoolController

        _CONTROLLER = ThreadpoolController()
    return _CONTROLLER.limit(limits=1)


_CONTROLLER = None


# ---- inputs --------------------------------------------------------------------------------


def trial_matrices(trial, profile: str | None = None) -> TaxonomyMatrices:
    """Taxonomy matrices of one trial (TaxonomyMatrices, Trial or trial folder)."""
    if isinstance(trial, TaxonomyMatrices):
        return trial
    from rcbht.features import matrices_from_taxonomy
    from rcbht.trial import Trial, read_trial

    if not isinstance(trial, Trial):
        trial = read_trial(trial)
    from rcbht.taxonomy import analyze  # the upper layers; imported late (optional at import)

    taxonomy = analyze(trial, profile) if profile is not None else analyze(trial)
    return matrices_from_taxonomy(taxonomy, trial.state_times_s, trial.t_end_s, trial.name)


def parse_label(label) -> int:
    """1 for success, 0 for failure (accepts bool/int or 'success'/'failure')."""
    if isinstance(label, str):
        low = label.strip().lower()
        if low in ("success", "s", "1", "true"):
            return 1
        if low in ("failure", "f", "0", "false"):
            return 0
        raise ValueError(f"label {label!r}: expected 'success' or 'failure'")
    return 1 if int(label) else 0


# ---- serialisable linear and tree ensemble scorers -----------------------------------------


def _linear_from_sklearn(scaler, lr) -> dict:
    return {
        "kind": "logistic_regression",
        "mean": scaler.mean_.tolist(),
        "scale": scaler.scale_.tolist(),
        "coef": lr.coef_.ravel().tolist(),
        "intercept": float(lr.intercept_[0]),
    }


def _gbt_from_sklearn(gbt, X: np.ndarray) -> dict:
    trees = []
    for est in gbt.estimators_[:, 0]:
        t = est.tree_
        left, right = t.children_left.copy(), t.children_right.copy()
        leaf_val = t.value[:, 0, 0].astype(float).copy()
        w = t.weighted_n_node_samples.astype(float)
        node_val = leaf_val.copy()
        # Internal node values as the weight-averaged leaf values below them, so that
        # per-feature path contributions add up exactly to the leaf value (Saabas).
        for node in range(t.node_count - 1, -1, -1):
            if left[node] != -1:
                wl, wr = w[left[node]], w[right[node]]
                tot = wl + wr
                node_val[node] = (
                    (wl * node_val[left[node]] + wr * node_val[right[node]]) / tot
                    if tot > 0 else 0.5 * (node_val[left[node]] + node_val[right[node]])
                )
        trees.append({
            "left": left.tolist(),
            "right": right.tolist(),
            "feature": t.feature.tolist(),
            "threshold": t.threshold.astype(float).tolist(),
            "value": node_val.tolist(),
        })
    model = {"kind": "gradient_boosting", "learning_rate": float(gbt.learning_rate),
             "init": 0.0, "trees": trees}
    # The constant term: sklearn's decision function minus the trees' sum on one row.
    row = X[:1]
    model["init"] = float(gbt.decision_function(row).ravel()[0] - _gbt_raw(model, row)[0])
    return model


def _tree_leaves(tree: Mapping, X32: np.ndarray) -> np.ndarray:
    left = np.asarray(tree["left"])
    right = np.asarray(tree["right"])
    feat = np.asarray(tree["feature"])
    thr = np.asarray(tree["threshold"])
    node = np.zeros(X32.shape[0], dtype=int)
    rows = np.arange(X32.shape[0])
    while True:
        internal = left[node] != -1
        if not internal.any():
            return node
        f = np.where(internal, feat[node], 0)
        go_left = X32[rows, f] <= thr[node]
        node = np.where(internal, np.where(go_left, left[node], right[node]), node)


def _f32(X: np.ndarray) -> np.ndarray:
    # sklearn trees compare float32 inputs against float64 thresholds.
    return np.asarray(X, dtype=np.float32).astype(np.float64)


def _gbt_raw(model: Mapping, X: np.ndarray) -> np.ndarray:
    X32 = _f32(X)
    raw = np.full(X.shape[0], float(model["init"]))
    lr = float(model["learning_rate"])
    for tree in model["trees"]:
        raw += lr * np.asarray(tree["value"])[_tree_leaves(tree, X32)]
    return raw


def _gbt_contributions(model: Mapping, x: np.ndarray) -> np.ndarray:
    x32 = _f32(x[None, :])[0]
    contrib = np.zeros(x.shape[0])
    lr = float(model["learning_rate"])
    for tree in model["trees"]:
        left, right, feat, thr = tree["left"], tree["right"], tree["feature"], tree["threshold"]
        value = tree["value"]
        node = 0
        while left[node] != -1:
            f = feat[node]
            child = left[node] if x32[f] <= thr[node] else right[node]
            contrib[f] += lr * (value[child] - value[node])
            node = child
    return contrib


def score_raw(model: Mapping, X: np.ndarray) -> np.ndarray:
    """Uncalibrated decision score (log-odds scale) of a serialised scorer."""
    X = np.asarray(X, dtype=float)
    if model["kind"] == "logistic_regression":
        z = (X - np.asarray(model["mean"])) / np.asarray(model["scale"])
        return z @ np.asarray(model["coef"]) + float(model["intercept"])
    if model["kind"] == "gradient_boosting":
        return _gbt_raw(model, X)
    raise ModelFormatError(f"unknown scorer kind {model['kind']!r}")


def score_contributions(model: Mapping, x: np.ndarray) -> np.ndarray:
    """Per-feature additive contributions to `score_raw` of one feature vector."""
    x = np.asarray(x, dtype=float)
    if model["kind"] == "logistic_regression":
        z = (x - np.asarray(model["mean"])) / np.asarray(model["scale"])
        return z * np.asarray(model["coef"])
    return _gbt_contributions(model, x)


def _sigmoid(v: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * np.asarray(v, dtype=float)))


def _calibrated(model: Mapping, calib, X: np.ndarray) -> np.ndarray:
    """Calibrated P(success): Platt `[a, b]` (sigmoid(a·s + b)) or an isotonic map
    `{"kind": "isotonic", "x": [...], "y": [...]}` (piecewise linear in the raw score,
    constant beyond its ends)."""
    return _apply_calibration(calib, score_raw(model, X))


def _apply_calibration(calib, scores: np.ndarray) -> np.ndarray:
    scores = np.asarray(scores, dtype=float)
    if isinstance(calib, Mapping):
        if calib.get("kind") != "isotonic":
            raise ModelFormatError(f"unknown calibration kind {calib.get('kind')!r}")
        return np.interp(scores, np.asarray(calib["x"], float), np.asarray(calib["y"], float))
    return _sigmoid(float(calib[0]) * scores + float(calib[1]))


def _fit_isotonic(scores: np.ndarray, y: np.ndarray, prior_weight: float = 1.0) -> dict:
    """Isotonic calibration map of out-of-fold scores; each step's probability is shrunk
    towards the class prior by `prior_weight` pseudo-trials (a step of three trials of one
    class does not say 0 or 1)."""
    from sklearn.isotonic import IsotonicRegression

    iso = IsotonicRegression(out_of_bounds="clip", y_min=0.0, y_max=1.0)
    iso.fit(scores, y)
    x = np.asarray(iso.X_thresholds_, float)
    p = np.asarray(iso.y_thresholds_, float)
    # trials per step: the sorted scores between consecutive distinct step values
    order = np.sort(scores)
    counts = np.array([np.sum(np.isclose(iso.predict(order), v)) for v in p], float)
    prior = float(np.mean(y))
    p = (p * counts + prior * prior_weight) / (counts + prior_weight)
    return {"kind": "isotonic", "x": x.tolist(), "y": p.tolist()}


def _cv_calibration_brier(kind: str, scores: np.ndarray, y: np.ndarray, seed: int) -> float:
    """Brier of a calibrator fitted and scored on disjoint folds of the out-of-fold scores."""
    from sklearn.model_selection import StratifiedKFold

    k = int(min(5, np.bincount(y, minlength=2).min()))
    if k < 2:
        return math.inf
    p = np.zeros(len(y))
    for train, test in StratifiedKFold(k, shuffle=True, random_state=seed).split(scores, y):
        calib = (_fit_isotonic(scores[train], y[train]) if kind == "isotonic"
                 else _platt(scores[train], y[train]))
        p[test] = _apply_calibration(calib, scores[test])
    return _brier(p, y)


# ---- the optional pRCBHT feature group ---------------------------------------------------


def _llb_trial(m: TaxonomyMatrices):
    from rcbht.state_llbs import LLBTrial

    return LLBTrial(m.name or "trial", {a: np.asarray(v, float) for a, v in m.llbs.items()},
                    tuple(float(v) for v in m.state_times_s), float(m.t_end_s))


def _prcbht_fit(profile: str, mats: Sequence[TaxonomyMatrices], y: np.ndarray):
    """A pRCBHT fitted as in its own protocol: successes whose state file has four times."""
    from rcbht.prcbht import PRCBHT

    succ = [_llb_trial(m) for m, v in zip(mats, y, strict=True)
            if v == 1 and len(m.state_times_s) == 4]
    if not succ:
        raise ValueError("pRCBHT features: no training success with four state times")
    return PRCBHT(profile).fit(succ)


def _prcbht_block(model, mats: Sequence[TaxonomyMatrices]) -> np.ndarray:
    """(n, 6): per verified state, the pRCBHT belief and whether it passes the SVL."""
    rows = []
    for m in mats:
        beliefs = model.predict(_llb_trial(m))["beliefs"]
        row = []
        for state in VERIFIED_STATES:
            b = beliefs[state]
            row += [float(b["belief"] or 0.0), 1.0 if b["passed"] else 0.0]
        rows.append(row)
    return np.asarray(rows, float).reshape(len(rows), 2 * len(VERIFIED_STATES))


def _prcbht_oof_block(profile, mats, y, groups, n_splits, seed):
    """Out-of-fold block for the training trials, and the pRCBHT fitted on all of them."""
    block = np.zeros((len(mats), 2 * len(VERIFIED_STATES)))
    splits = _cv_splits(y, groups, n_splits, seed)
    for train, test in splits:
        model = _prcbht_fit(profile, [mats[i] for i in train], y[train])
        block[test] = _prcbht_block(model, [mats[i] for i in test])
    final = _prcbht_fit(profile, mats, y)
    if not splits:
        block = _prcbht_block(final, mats)
    return block, final


def _with_block(prefix: Mapping[int, np.ndarray], block: np.ndarray) -> dict[int, np.ndarray]:
    """Append the pRCBHT block; a prefix of n states keeps the beliefs of its states only."""
    out = {}
    for n, X in prefix.items():
        b = block.copy()
        b[:, 2 * max(n - 1, 0):] = 0.0  # n=2 keeps Rotation, n=3 Rotation+Snap, n=4 all
        out[n] = np.hstack([X, b])
    return out


def _prcbht_from_json(data: Mapping):
    from rcbht.prcbht import PRCBHT
    from rcbht.prcbht_settings import PRCBHTSettings
    from rcbht.training import StateTables

    model = PRCBHT(data["profile"], llb_source=data.get("llb_source", "taxonomy"),
                   cv_folds=data.get("cv_folds", 5))
    model.settings_ = PRCBHTSettings.from_json(data["settings"])
    model.tables_ = {s: StateTables.from_json(data["tables"][s]) for s in VERIFIED_STATES}
    model.thresholds_ = {s: float(data["thresholds"][s]) for s in VERIFIED_STATES}
    model.training_ = data["training"]
    model.cv_results_ = data.get("cv_results")
    return model


# ---- the learned failed-state head -------------------------------------------------------


def parse_failed_state(value) -> str | None:
    """'Rotation' | 'Snap' | 'Mating' | None from a label such as "2 Rotation" or "Mating"
    (manifests' failed_state column); empty or unknown -> None."""
    if value is None:
        return None
    low = str(value).strip().lower()
    if "insertion" in low:  # the state files' name for Snap
        return "Snap"
    for state in VERIFIED_STATES:
        if state.lower() in low:
            return state
    return None


def _softmax(z: np.ndarray) -> np.ndarray:
    z = z - z.max(axis=1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=1, keepdims=True)


def _head_logits(head: Mapping, X: np.ndarray) -> np.ndarray:
    z = (np.atleast_2d(np.asarray(X, float)) - np.asarray(head["mean"])) / np.asarray(
        head["scale"])
    return (z @ np.asarray(head["coef"]).T + np.asarray(head["intercept"])) / float(
        head["temperature"])


def _fit_softmax(X: np.ndarray, y: np.ndarray, C: float):
    from sklearn.linear_model import LogisticRegression
    from sklearn.preprocessing import StandardScaler

    scaler = StandardScaler().fit(X)
    scaler.scale_ = np.where(scaler.scale_ > 0, scaler.scale_, 1.0)
    lr = LogisticRegression(C=C, class_weight="balanced", max_iter=2000)
    lr.fit(scaler.transform(X), y)
    coef, intercept = lr.coef_, lr.intercept_
    if coef.shape[0] == 1:  # two classes: sklearn keeps one row; as a softmax, (-w/2, +w/2)
        coef = np.vstack([-0.5 * coef[0], 0.5 * coef[0]])
        intercept = np.array([-0.5 * intercept[0], 0.5 * intercept[0]])
    return {"classes": [str(c) for c in lr.classes_], "mean": scaler.mean_.tolist(),
            "scale": scaler.scale_.tolist(), "coef": coef.tolist(),
            "intercept": intercept.tolist(), "temperature": 1.0}


def _fit_temperature(logits: np.ndarray, y_idx: np.ndarray) -> float:
    """Temperature T minimising the out-of-fold log loss of softmax(logits / T)."""
    from scipy.optimize import minimize_scalar

    def loss(log_t: float) -> float:
        p = _softmax(logits / math.exp(log_t))
        return -float(np.mean(np.log(np.clip(p[np.arange(len(y_idx)), y_idx], 1e-12, None))))

    return float(math.exp(minimize_scalar(loss, bounds=(-3.0, 3.0), method="bounded").x))


def fit_failed_state_head(X: np.ndarray, states: Sequence[str | None], C: float = 0.1,
                          seed: int = 0) -> dict | None:
    """A class-balanced, L2-regularised multinomial logistic regression naming the failed
    state from the features of a failed trial, temperature-calibrated on out-of-fold logits.

    Only states labelled at least twice become classes (the rule names the others); None
    when fewer than one such class exists.
    """
    labels = np.asarray([s if s in VERIFIED_STATES else "" for s in states], dtype=object)
    counts = {s: int(np.sum(labels == s)) for s in VERIFIED_STATES}
    classes = [s for s in VERIFIED_STATES if counts[s] >= 2]
    if not classes:
        return None
    keep = np.isin(labels, classes)
    Xk, yk = np.asarray(X, float)[keep], labels[keep].astype(str)
    if len(classes) == 1:  # one learnable state: it is the head's only answer
        return {"classes": classes, "mean": [0.0] * X.shape[1], "scale": [1.0] * X.shape[1],
                "coef": [[0.0] * X.shape[1]], "intercept": [0.0], "temperature": 1.0,
                "counts": counts, "C": float(C)}
    from sklearn.model_selection import StratifiedKFold

    k = min(4, min(counts[s] for s in classes))
    logits = np.zeros((len(yk), len(classes)))
    for train, test in StratifiedKFold(k, shuffle=True, random_state=seed).split(Xk, yk):
        fold = _fit_softmax(Xk[train], yk[train], C)
        part = _head_logits(fold, Xk[test])
        idx = [fold["classes"].index(c) if c in fold["classes"] else None for c in classes]
        logits[test] = np.column_stack([part[:, i] if i is not None else np.full(len(test), -30.0)
                                        for i in idx])
    head = _fit_softmax(Xk, yk, C)
    head["temperature"] = _fit_temperature(logits, np.asarray([classes.index(c) for c in yk]))
    head.update(counts=counts, C=float(C))
    return head


def failed_state_proba(head: Mapping, X: np.ndarray, reached: np.ndarray) -> np.ndarray:
    """(n, len(head classes)) calibrated probabilities, zero for states not reached
    (`reached`: (n, 4) booleans, Approach..Mating), renormalised over the reached ones."""
    p = _softmax(_head_logits(head, X))
    cols = [STATES.index(c) for c in head["classes"]]
    p = p * np.asarray(reached, bool)[:, cols]
    total = p.sum(axis=1, keepdims=True)
    return np.divide(p, total, out=np.zeros_like(p), where=total > 0)


# ---- fitting -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Candidate:
    """One model family + hyper-parameters considered by the inner cross-validation."""

    kind: str
    params: Mapping[str, float]

    @property
    def label(self) -> str:
        args = ",".join(f"{k}={v}" for k, v in sorted(self.params.items()))
        return f"{self.kind}({args})"


def _fit_scorer(cand: Candidate, X: np.ndarray, y: np.ndarray, seed: int) -> dict:
    from sklearn.utils.class_weight import compute_sample_weight

    weights = compute_sample_weight("balanced", y)
    if cand.kind == "logistic_regression":
        from sklearn.linear_model import LogisticRegression
        from sklearn.preprocessing import StandardScaler

        scaler = StandardScaler().fit(X)
        scaler.scale_ = np.where(scaler.scale_ > 0, scaler.scale_, 1.0)
        # newton-cg: ~10x faster than lbfgs on these 700 weighted, correlated features
        lr = LogisticRegression(C=float(cand.params["C"]), solver="newton-cg", max_iter=1000)
        lr.fit(scaler.transform(X), y, sample_weight=weights)
        return _linear_from_sklearn(scaler, lr)
    if cand.kind == "gradient_boosting":
        from sklearn.ensemble import GradientBoostingClassifier

        gbt = GradientBoostingClassifier(
            n_estimators=int(cand.params["n_estimators"]),
            max_depth=int(cand.params["max_depth"]),
            learning_rate=float(cand.params["learning_rate"]),
            subsample=0.8,
            max_features="sqrt",
            random_state=seed,
        )
        gbt.fit(X, y, sample_weight=weights)
        return _gbt_from_sklearn(gbt, X)
    raise ValueError(f"unknown model kind {cand.kind!r}")


def _platt(scores: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Platt scaling p = sigmoid(a·s + b), fitted on out-of-fold scores (balanced weights)."""
    from sklearn.linear_model import LogisticRegression

    if len(np.unique(y)) < 2 or np.ptp(scores) == 0:
        return 1.0, 0.0
    lr = LogisticRegression(C=1e4, max_iter=5000)
    lr.fit(scores.reshape(-1, 1), y)
    return float(lr.coef_[0, 0]), float(lr.intercept_[0])


def _cv_splits(y: np.ndarray, groups: np.ndarray, n_splits: int, seed: int):
    from sklearn.model_selection import StratifiedGroupKFold

    n_groups_min = min(len(np.unique(groups[y == c])) for c in (0, 1))
    k = min(n_splits, n_groups_min)
    if k < 2:
        return []
    return list(StratifiedGroupKFold(n_splits=k, shuffle=True, random_state=seed).split(
        np.zeros(len(y)), y, groups))


def _oof_scores(cand, X, y, splits, seed) -> np.ndarray | None:
    oof = np.full(len(y), np.nan)
    for train, test in splits:
        if len(np.unique(y[train])) < 2:
            return None
        oof[test] = score_raw(_fit_scorer(cand, X[train], y[train], seed), X[test])
    return oof


def _best_cut(p: np.ndarray, y: np.ndarray, prior: float) -> float:
    """The cut maximising out-of-fold balanced accuracy; among ties, the one nearest the
    training success rate (midpoints between sorted probabilities)."""
    q = np.unique(np.concatenate([[0.0, 1.0], p]))
    cands = np.concatenate([[prior], 0.5 * (q[1:] + q[:-1])])
    scores = [(_balanced_accuracy((p >= c).astype(int), y), -abs(c - prior)) for c in cands]
    return float(cands[max(range(len(cands)), key=lambda i: scores[i])])


def _brier(p: np.ndarray, y: np.ndarray) -> float:
    return float(np.mean((p - y) ** 2))


def _balanced_accuracy(pred: np.ndarray, y: np.ndarray) -> float:
    rates = [float(np.mean(pred[y == c] == c)) for c in (0, 1) if np.any(y == c)]
    return float(np.mean(rates)) if rates else math.nan


class SnapVerifier:
    """Calibrated success/failure verifier with a failed-state head (scikit-learn-like).

    Hyper-parameters only in the constructor; learned state in attributes ending in `_`.

    model_type: "auto" (chosen by inner grouped CV), "logistic_regression" or
        "gradient_boosting".
    lr_Cs: inverse L2 strengths tried for the logistic regression.
    gbt_grid: (n_estimators, max_depth, learning_rate) triples tried for the trees.
    inner_folds: folds of the grouped, stratified inner cross-validation (selection and the
        out-of-fold scores the Platt calibration is fitted on).
    caps_s: per-state window caps in s after the state's start (Mating default 2 s).
    use_state_features: False drops the state-file feature group (leak control).
    threshold: success iff calibrated P(success) >= threshold; "prior" (default) uses the
        training set's success rate, the cut that maximises balanced accuracy for calibrated
        probabilities (the classes are unbalanced: 54/13 in real_hiro); "cv" the cut that
        maximises the out-of-fold balanced accuracy of the inner CV (measured: no better).
    random_state: seed of the folds and of the trees' subsampling.
    profile: taxonomy profile of `rcbht.taxonomy.analyze` (default rcbht-2016).
    prcbht_profile: None (default), or a pRCBHT profile whose per-state beliefs and SVL
        verdicts become features (group "prcbht"; out-of-fold for the training trials).
    feature_states: the automaton states whose window features the model reads (None,
        default: all four). In a deterministic simulator the free-space Approach (and, less,
        Rotation) encodes the deviation and so the outcome of a sweep: ("Snap", "Mating")
        makes the verdict rest on the contact evidence only (issue 7).
    calibration: how the chosen model's out-of-fold scores become P(success): "platt"
        (default; sigmoid(a·s + b)), "isotonic" (a monotone step map, each step shrunk
        towards the class prior by one pseudo-trial), or "auto" (whichever has the lower
        Brier when fitted and scored on disjoint folds of those out-of-fold scores).
    """

    def __init__(
        self,
        model_type: str = "auto",
        lr_Cs: Sequence[float] = (0.01, 0.1, 1.0),
        gbt_grid: Sequence[Sequence[float]] = ((60, 2, 0.1), (60, 3, 0.1)),
        inner_folds: int = 4,
        caps_s: Mapping[str, float] | None = None,
        use_state_features: bool = True,
        threshold: float | str = "prior",
        random_state: int = 0,
        profile: str | None = None,
        prcbht_profile: str | None = None,
        calibration: str = "platt",
        feature_states: Sequence[str] | None = None,
    ) -> None:
        self.model_type = model_type
        self.lr_Cs = lr_Cs
        self.gbt_grid = gbt_grid
        self.inner_folds = inner_folds
        self.caps_s = caps_s
        self.use_state_features = use_state_features
        self.threshold = threshold
        self.random_state = random_state
        self.profile = profile
        self.prcbht_profile = prcbht_profile
        self.calibration = calibration
        self.feature_states = feature_states

    # -- helpers
    def get_params(self) -> dict:
        return {
            "model_type": self.model_type,
            "lr_Cs": [float(c) for c in self.lr_Cs],
            "gbt_grid": [[float(v) for v in g] for g in self.gbt_grid],
            "inner_folds": int(self.inner_folds),
            "caps_s": dict(self.caps_s) if self.caps_s else None,
            "use_state_features": bool(self.use_state_features),
            "threshold": self.threshold if isinstance(self.threshold, str)
            else float(self.threshold),
            "random_state": int(self.random_state),
            "profile": self.profile,
            "prcbht_profile": self.prcbht_profile,
            "calibration": self.calibration,
            "feature_states": None if self.feature_states is None
            else list(self.feature_states),
        }

    def _extractor(self) -> FeatureExtractor:
        return FeatureExtractor(caps_s={**DEFAULT_CAPS_S, **(self.caps_s or {})})

    def _all_names(self) -> list[str]:
        return feature_names(include_prcbht=self.prcbht_profile is not None)

    def _columns(self) -> np.ndarray:
        names = self._all_names()
        if self.feature_states is not None:
            bad = [st for st in self.feature_states if st not in STATES]
            if bad or not self.feature_states:
                raise ValueError(f"feature_states: a non-empty subset of {', '.join(STATES)}, "
                                 f"got {list(self.feature_states)}")
        keep = [(self.use_state_features or feature_group(n) != "state_file")
                and (self.feature_states is None or feature_state(n) is None
                     or feature_state(n) in self.feature_states) for n in names]
        return np.flatnonzero(keep)

    def _candidates(self) -> list[Candidate]:
        cands: list[Candidate] = []
        if self.model_type in ("auto", "logistic_regression"):
            cands += [Candidate("logistic_regression", {"C": float(c)}) for c in self.lr_Cs]
        if self.model_type in ("auto", "gradient_boosting"):
            cands += [
                Candidate("gradient_boosting", {"n_estimators": int(n), "max_depth": int(d),
                                                "learning_rate": float(r)})
                for n, d, r in self.gbt_grid
            ]
        if not cands:
            raise ValueError(f"model_type {self.model_type!r}: expected auto, "
                             "logistic_regression or gradient_boosting")
        return cands

    def features(self, trials: Sequence, n_states: int = len(STATES)) -> np.ndarray:
        """Full feature matrix (every group, `_all_names()` order) of `trials`."""
        return self.prefix_features(trials, (n_states,))[n_states]

    def _base_prefix(self, mats: Sequence[TaxonomyMatrices], ns=(2, 3, 4)):
        fe = self._extractor()
        rows = [fe.transform_prefixes(m, ns) for m in mats]
        return {n: np.asarray([r[n] for r in rows], float).reshape(len(rows), -1) for n in ns}

    def prefix_features(self, trials: Sequence, ns=(2, 3, 4)) -> dict[int, np.ndarray]:
        """Feature matrices knowing only the first n states, n = 2, 3, 4 (with the pRCBHT
        group when the model uses it: it must then be fitted)."""
        mats = [trial_matrices(t, self.profile) for t in trials]
        prefix = self._base_prefix(mats, ns)
        if self.prcbht_profile is None:
            return prefix
        if not hasattr(self, "prcbht_"):
            raise RuntimeError("the pRCBHT feature group needs a fitted model")
        return _with_block(prefix, _prcbht_block(_prcbht_from_json(self.prcbht_), mats))

    # -- fit
    def fit(self, trials: Sequence, labels: Sequence, groups: Sequence | None = None,
            failed_states: Sequence | None = None):
        """Fit on trials (TaxonomyMatrices / Trial / folder) with success/failure labels.

        `groups`: trials sharing a group (near-duplicate runs, aliases) are never split
        between the inner folds; default: every trial its own group.
        `failed_states`: optional per-trial failed state of the failures ("Rotation" |
        "Snap" | "Mating" | None, or manifest text such as "2 Rotation"); given, a learned
        head names the failed state (else the rule of `failed_state_from`).
        """
        if len(trials) != len(labels):
            raise ValueError(f"{len(trials)} trials but {len(labels)} labels")
        mats = [trial_matrices(t, self.profile) for t in trials]
        prefix = self._base_prefix(mats)
        if self.prcbht_profile is not None:
            y = np.asarray([parse_label(v) for v in labels], dtype=int)
            g = np.asarray(groups if groups is not None else np.arange(len(y)))
            block, model = _prcbht_oof_block(self.prcbht_profile, mats, y, g, self.inner_folds,
                                             self.random_state)
            self.prcbht_ = model.to_json()
            prefix = _with_block(prefix, block)
        return self.fit_features(prefix, labels, groups, failed_states)

    def fit_features(
        self, prefix: Mapping[int, np.ndarray], labels: Sequence, groups: Sequence | None = None,
        failed_states: Sequence | None = None,
    ):
        """Fit from precomputed `prefix_features` (lets the protocol reuse features)."""
        y = np.asarray([parse_label(v) for v in labels], dtype=int)
        if failed_states is not None and len(failed_states) != len(y):
            raise ValueError(f"{len(y)} labels but {len(failed_states)} failed states")
        if len(y) == 0:
            raise ValueError("no training trials")
        if len(np.unique(y)) < 2:
            raise ValueError("training needs both successes and failures "
                             f"(got only {'successes' if y[0] else 'failures'})")
        import sklearn

        # inputs are validated once here (finite, 2-D); skip sklearn's per-call re-validation
        if not all(np.isfinite(np.asarray(prefix[n], float)).all() for n in prefix):
            raise ValueError("features contain NaN or infinite values")
        with _single_thread(), sklearn.config_context(assume_finite=True,
                                                      skip_parameter_validation=True):
            return self._fit_features(prefix, y, groups, failed_states)

    def _fit_features(self, prefix, y, groups, failed_states=None):
        g = np.asarray(groups if groups is not None else np.arange(len(y)))
        cols = self._columns()
        X = np.asarray(prefix[4], float)[:, cols]
        splits = _cv_splits(y, g, self.inner_folds, self.random_state)
        if self.calibration not in CALIBRATIONS:
            raise ValueError(f"calibration {self.calibration!r}: expected "
                             f"{', '.join(CALIBRATIONS)}")
        if isinstance(self.threshold, str):
            if self.threshold not in ("prior", "cv"):
                raise ValueError(f"threshold {self.threshold!r}: a number, 'prior' or 'cv'")
            cut = float(np.mean(y))
        else:
            cut = float(self.threshold)
        self.threshold_ = cut
        cands = self._candidates()
        report = []
        best = None
        for cand in cands:
            oof = _oof_scores(cand, X, y, splits, self.random_state) if splits else None
            if oof is None:
                report.append({"candidate": cand.label, "brier": None, "balanced_accuracy": None})
                continue
            calib = _platt(oof, y)
            p = _sigmoid(calib[0] * oof + calib[1])
            entry = {"candidate": cand.label, "brier": _brier(p, y),
                     "balanced_accuracy": _balanced_accuracy((p >= cut).astype(int), y)}
            report.append(entry)
            key = (entry["brier"], -entry["balanced_accuracy"])
            if best is None or key < best[0]:
                best = (key, cand, calib, p, oof)
        calibration = [1.0, 0.0]
        self.calibration_selection_ = None
        if best is None:  # too few trials for cross-validation: first candidate, no calibration
            cand = cands[0]
        else:
            _, cand, calib, p_best, oof_best = best
            calibration = [float(calib[0]), float(calib[1])]
            if self.calibration in ("isotonic", "auto"):
                iso = _fit_isotonic(oof_best, y)
                if self.calibration == "isotonic":
                    calibration = iso
                else:  # the calibrator with the lower Brier on held-out out-of-fold scores
                    briers = {k: _cv_calibration_brier(k, oof_best, y, self.random_state)
                              for k in ("platt", "isotonic")}
                    self.calibration_selection_ = briers
                    if briers["isotonic"] < briers["platt"]:
                        calibration = iso
                p_best = _apply_calibration(calibration, oof_best)
            if self.threshold == "cv":
                self.threshold_ = _best_cut(p_best, y, cut)
        self.selection_ = report
        self.candidate_ = cand.label
        self.scorer_ = _fit_scorer(cand, X, y, self.random_state)
        self.calibration_ = calibration
        # failed-state head: calibrated L2 logistic regressions on state prefixes
        head_cand = Candidate("logistic_regression", {"C": 0.1})
        self.state_heads_ = {}
        for n, state in zip((2, 3), VERIFIED_STATES[:2], strict=True):
            Xn = np.asarray(prefix[n], float)[:, cols]
            oof = _oof_scores(head_cand, Xn, y, splits, self.random_state) if splits else None
            hcal = _platt(oof, y) if oof is not None else (1.0, 0.0)
            self.state_heads_[state] = {
                "scorer": _fit_scorer(head_cand, Xn, y, self.random_state),
                "calibration": [float(hcal[0]), float(hcal[1])],
            }
        self.failed_state_head_ = None
        if failed_states is not None:
            fails = np.flatnonzero(y == 0)
            self.failed_state_head_ = fit_failed_state_head(
                X[fails], [parse_failed_state(failed_states[i]) for i in fails],
                seed=self.random_state)
        names = self._all_names()
        self.feature_names_ = [names[i] for i in cols]
        self.columns_ = cols.tolist()
        self.n_train_ = int(len(y))
        self.class_counts_ = {"success": int(y.sum()), "failure": int(len(y) - y.sum())}
        return self

    # -- predict
    def _check_fitted(self) -> None:
        if not hasattr(self, "scorer_"):
            raise RuntimeError("SnapVerifier is not fitted: call fit() or load() first")

    def predict_proba_features(self, X_full: np.ndarray) -> np.ndarray:
        """(n, 2) [P(failure), P(success)] from full feature rows (`features()` order)."""
        self._check_fitted()
        X = np.atleast_2d(np.asarray(X_full, float))[:, self.columns_]
        with _single_thread():
            p = _calibrated(self.scorer_, self.calibration_, X)
        return np.column_stack([1.0 - p, p])

    def predict_proba(self, trials: Sequence) -> np.ndarray:
        """(n, 2) array [P(failure), P(success)], calibrated."""
        return self.predict_proba_features(self.features(trials))

    def predict(self, trials: Sequence) -> list[str]:
        """'success' or 'failure' per trial."""
        p = self.predict_proba(trials)[:, 1]
        return ["success" if v >= self.threshold_ else "failure" for v in p]

    def state_beliefs_features(self, prefix: Mapping[int, np.ndarray]) -> np.ndarray:
        """(n, 3) calibrated P(success) knowing the states up to Rotation, Snap, Mating."""
        self._check_fitted()
        out = []
        for n, state in zip((2, 3), VERIFIED_STATES[:2], strict=True):
            head = self.state_heads_[state]
            X = np.atleast_2d(np.asarray(prefix[n], float))[:, self.columns_]
            out.append(_calibrated(head["scorer"], head["calibration"], X))
        out.append(self.predict_proba_features(prefix[4])[:, 1])
        return np.column_stack(out)

    def failed_state_from(self, reached: Sequence[bool], beliefs: Sequence[float],
                          success: bool) -> str | None:
        """The failed state of one trial: None for a success; else the first verified state
        that was never completed (the recording stops before the next state starts), else the
        first state whose prefix belief falls below the threshold, else Mating."""
        if success:
            return None
        # reached = [Approach, Rotation, Snap, Mating]
        for i, state in enumerate(VERIFIED_STATES[:2]):
            if not reached[i + 2]:  # Snap (resp. Mating) never entered
                return state
        for state, b in zip(VERIFIED_STATES, beliefs, strict=True):
            if b < self.threshold_:
                return state
        return "Mating"

    def failed_states_features(self, X_full: np.ndarray, reached: np.ndarray,
                               beliefs: np.ndarray, success: Sequence[bool]) -> list[str | None]:
        """Failed state per trial: the learned head's most probable reached state, or the
        rule of `failed_state_from` where the model has no head, where the rule names a state
        labelled only once in training (too rare to learn), or where none of the head's
        states was reached."""
        reached = np.atleast_2d(np.asarray(reached, bool))
        rule = [self.failed_state_from(r, b, s)
                for r, b, s in zip(reached, beliefs, success, strict=True)]
        head = getattr(self, "failed_state_head_", None)
        if head is None:
            return rule
        X = np.atleast_2d(np.asarray(X_full, float))[:, self.columns_]
        p = failed_state_proba(head, X, reached)
        out = []
        for k, name in enumerate(rule):
            if name is None or head["counts"].get(name) == 1 or p[k].sum() == 0:
                out.append(name)
            else:
                out.append(head["classes"][int(np.argmax(p[k]))])
        return out

    def verify(self, trials: Sequence, top_k: int = 0) -> list[dict]:
        """Per trial: verdict, failed_state, per-state beliefs and (top_k>0) contributions."""
        self._check_fitted()
        mats = [trial_matrices(t, self.profile) for t in trials]
        prefix = self.prefix_features(mats)
        with _single_thread():
            beliefs = self.state_beliefs_features(prefix)
        names = feature_names()
        i_reached = [names.index(f"{s}.reached") for s in STATES]
        reached_all = np.asarray(prefix[4], float)[:, i_reached] > 0.5
        success_all = beliefs[:, 2] >= self.threshold_
        failed = self.failed_states_features(prefix[4], reached_all, beliefs, success_all)
        results = []
        for k, m in enumerate(mats):
            p = float(beliefs[k, 2])
            success = bool(success_all[k])
            reached = [bool(v) for v in reached_all[k]]
            res = {
                "trial": m.name,
                "verdict": "success" if success else "failure",
                "p_success": p,
                "threshold": float(self.threshold_),
                "failed_state": failed[k],
                "beliefs": {s: float(beliefs[k, j]) for j, s in enumerate(VERIFIED_STATES)},
                "states_reached": [s for s, r in zip(STATES, reached, strict=True) if r],
            }
            if top_k:
                res["top_features"] = self.explain_features(prefix[4][k], top_k)
            results.append(res)
        return results

    def explain_features(self, x_full: np.ndarray, top_k: int = 10) -> list[dict]:
        """Top features by |contribution| to the calibrated log-odds of success."""
        self._check_fitted()
        x = np.asarray(x_full, float)[self.columns_]
        # on the calibrated log-odds for Platt; on the raw score for an isotonic map
        slope = 1.0 if isinstance(self.calibration_, Mapping) else float(self.calibration_[0])
        contrib = slope * score_contributions(self.scorer_, x)
        order = np.argsort(-np.abs(contrib), kind="stable")[:top_k]
        return [
            {"feature": self.feature_names_[i], "value": float(x[i]),
             "contribution": float(contrib[i])}
            for i in order if contrib[i] != 0.0
        ]

    # -- persistence
    def to_dict(self) -> dict:
        self._check_fitted()
        return {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "params": self.get_params(),
            "feature_names": self.feature_names_,
            "columns": self.columns_,
            "candidate": self.candidate_,
            "selection": self.selection_,
            "scorer": self.scorer_,
            "calibration": self.calibration_,
            "threshold": self.threshold_,
            "state_heads": self.state_heads_,
            "failed_state_head": getattr(self, "failed_state_head_", None),
            "n_train": self.n_train_,
            "class_counts": self.class_counts_,
            "meta": getattr(self, "meta_", {}),
            "prcbht": getattr(self, "prcbht_", None),
        }

    def save(self, path: str | os.PathLike) -> Path:
        """Write the model as plain JSON (temporary file, then rename)."""
        return write_atomic(path, json.dumps(self.to_dict(), allow_nan=False))

    @classmethod
    def from_dict(cls, data: Mapping, source: str = "model") -> SnapVerifier:
        fmt = data.get("format") if isinstance(data, Mapping) else None
        if fmt != FORMAT_NAME:
            raise ModelFormatError(f"{source}: not a SnapVerifier model file (format {fmt!r})")
        if data.get("format_version") not in READABLE_VERSIONS:
            raise ModelFormatError(
                f"{source}: SnapVerifier format version {data.get('format_version')!r} is not "
                f"supported (this code reads versions "
                f"{', '.join(map(str, READABLE_VERSIONS))})")
        p = data["params"]
        model = cls(
            model_type=p["model_type"], lr_Cs=tuple(p["lr_Cs"]),
            gbt_grid=tuple(tuple(g) for g in p["gbt_grid"]), inner_folds=p["inner_folds"],
            caps_s=p["caps_s"], use_state_features=p["use_state_features"],
            threshold=p["threshold"], random_state=p["random_state"], profile=p["profile"],
            prcbht_profile=p.get("prcbht_profile"), calibration=p.get("calibration", "platt"),
            feature_states=p.get("feature_states"),
        )
        names = model._all_names()
        if data["feature_names"] != [names[i] for i in data["columns"]]:
            raise ModelFormatError(f"{source}: feature names differ from this code's features")
        model.feature_names_ = list(data["feature_names"])
        model.columns_ = list(data["columns"])
        model.candidate_ = data["candidate"]
        model.selection_ = data["selection"]
        model.scorer_ = data["scorer"]
        calib = data["calibration"]
        model.calibration_ = dict(calib) if isinstance(calib, Mapping) else list(calib)
        model.threshold_ = float(data["threshold"])
        model.state_heads_ = dict(data["state_heads"])
        # version 1 files have no learned failed-state head: the rule names the state
        model.failed_state_head_ = data.get("failed_state_head")
        model.n_train_ = data["n_train"]
        model.class_counts_ = data["class_counts"]
        model.meta_ = dict(data.get("meta", {}))
        if model.prcbht_profile is not None:
            if not data.get("prcbht"):
                raise ModelFormatError(f"{source}: pRCBHT features without a pRCBHT model")
            model.prcbht_ = data["prcbht"]
        return model

    @classmethod
    def load(cls, path: str | os.PathLike) -> SnapVerifier:
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError:
            raise
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ModelFormatError(f"{path}: not a JSON model file ({exc})") from None
        return cls.from_dict(data, str(path))
