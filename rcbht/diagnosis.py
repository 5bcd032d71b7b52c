"""Deviation diagnosis: which approach deviation made a snap assembly fail (issue 11).

From one trial's wrench log and state times, :class:`DeviationDiagnoser` estimates the
deviation of the approach target that caused the failure:

* its **type** — ``x``, ``y`` or ``yaw`` (the authors' failure cases, ``pivot.md`` §7), with a
  calibrated probability per type;
* its **sign** (+1 / −1) with a probability;
* its **magnitude** (m for x and y, rad for yaw) with a one-sigma uncertainty.

A trial's deviation may combine several components (the authors' generator draws each with
probability ½). Its *type* is then the **dominant** component: the one with the largest
magnitude relative to the generator's range (:data:`TYPE_SCALES`: x 20 mm, y 10 mm, yaw
0.5 rad), so that "dominant" does not depend on units.

Inputs are what :mod:`rcbht` computes anyway, nothing from the robot or controller packages:

* the taxonomy features of the Approach and Rotation windows (:mod:`rcbht.features`: LLB
  shares, CT amplitudes, MC and primitive statistics per axis; a selection, see
  :data:`TAXONOMY_FEATURES`);
* the pRCBHT success beliefs per verified state (the bundled pRCBHT, optional);
* a few **contact signature** features the taxonomy does not keep: per axis the signed change
  of the mean wrench between the first and last 0.5 s of the Approach window; and, for the
  Approach, Rotation and Snap windows, the window's mean wrench and its signed extreme
  relative to the Approach baseline (its first 0.5 s) (N, N·m, in the log's frame; 0 for an
  unreached state). The sign of a lateral offset lives there: the taxonomy's labels and
  amplitudes are mostly unsigned.

The model is small and explainable (every part linear on standardised features, so a
diagnosis lists its largest feature contributions):

* type: multinomial logistic regression, calibrated by temperature scaling on grouped
  out-of-fold scores;
* sign: one logistic regression per type (constant when training saw one sign only);
* magnitude: one ridge regression per type on the magnitude; the uncertainty is the
  out-of-fold RMS error of that type.

Persistence is plain JSON (``format`` :data:`FORMAT_NAME`, ``format_version``
:data:`FORMAT_VERSION`); the scikit-learn objects are not pickled.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rcbht.features import AXES, FeatureExtractor, TaxonomyMatrices, feature_names, state_windows
from rcbht.writers import write_json_atomic

FORMAT_NAME = "snapsense.rcbht.DeviationDiagnoser"
FORMAT_VERSION = 1
DEVIATION_TYPES: tuple[str, ...] = ("x", "y", "yaw")
TYPE_SCALES: dict[str, float] = {"x": 0.02, "y": 0.01, "yaw": 0.5}
"""Range of each component in the authors' generator (m, m, rad; pivot.md §7)."""
TYPE_UNITS: dict[str, str] = {"x": "m", "y": "m", "yaw": "rad"}
DIAGNOSED_STATES: tuple[str, ...] = ("Approach", "Rotation", "Snap")
TAXONOMY_FEATURES: tuple[str, ...] = (
    "llb_share_FX", "llb_share_CT", "llb_share_PS", "llb_share_PL", "llb_share_AL",
    "llb_share_SH", "ct_count", "ct_amp_max", "llb_amp_mean", "mc_avg_mean", "mc_amp_max",
    "prim_mean", "prim_max", "prim_min", "prim_range", "prim_grad_absmax", "pimp_count",
    "nimp_count",
)
"""Per-state, per-axis features of :mod:`rcbht.features` the diagnoser uses."""
BELIEF_STATES: tuple[str, ...] = ("Rotation", "Snap", "Mating")
SIGNATURE_WINDOW_S = 0.5

_NAME_COMPONENT = re.compile(r"([+-])(x|y|r)(\d+(?:\.\d+)?)")


class DiagnosisError(ValueError):
    """Bad input for the diagnoser (one line, naming the file or parameter)."""


# ---- labels --------------------------------------------------------------------------------


@dataclass(frozen=True)
class DeviationLabel:
    """A known deviation of the approach target: dx, dy (m, world), dyaw (rad)."""

    dx_m: float = 0.0
    dy_m: float = 0.0
    dyaw_rad: float = 0.0

    def component(self, kind: str) -> float:
        return {"x": self.dx_m, "y": self.dy_m, "yaw": self.dyaw_rad}[kind]

    @property
    def is_zero(self) -> bool:
        return self.dx_m == 0.0 and self.dy_m == 0.0 and self.dyaw_rad == 0.0

    @property
    def n_components(self) -> int:
        return sum(1 for k in DEVIATION_TYPES if self.component(k) != 0.0)

    @property
    def dominant_type(self) -> str | None:
        """The component with the largest |value| / TYPE_SCALES (None if no deviation)."""
        if self.is_zero:
            return None
        rel = [abs(self.component(k)) / TYPE_SCALES[k] for k in DEVIATION_TYPES]
        return DEVIATION_TYPES[int(np.argmax(rel))]

    @property
    def sign(self) -> int:
        kind = self.dominant_type
        return 0 if kind is None else (1 if self.component(kind) > 0 else -1)

    @property
    def magnitude(self) -> float:
        kind = self.dominant_type
        return 0.0 if kind is None else abs(self.component(kind))

    def group_key(self) -> str:
        """Trials with the same offsets form one group for cross-validation."""
        return f"{self.dx_m:+.4f}{self.dy_m:+.4f}{self.dyaw_rad:+.4f}"


def parse_deviation_name(name: str) -> DeviationLabel | None:
    """Offsets encoded in an authors' folder name (``XX+x0.0075-y0.005+r0.26``,
    ``FC005b+x0.0075-z0.005-...``, ``..._YxYall-y0.0075+0.2618``); None if none is encoded.

    For a nested name (``XX+x0.0075__FC002+x0.0075``) the last part is used.
    """
    part = name.split("__")[-1]
    found: dict[str, float] = {}
    for sign, axis, value in _NAME_COMPONENT.findall(part):
        if axis not in found:
            found[axis] = float(value) * (1.0 if sign == "+" else -1.0)
    m = re.search(r"YxYall([+-]y\d+(?:\.\d+)?)([+-]\d+(?:\.\d+)?)", part)
    if m and "r" not in found:
        found["r"] = float(m.group(2))
    if not found:
        return None
    return DeviationLabel(found.get("x", 0.0), found.get("y", 0.0), found.get("r", 0.0))


def read_labels_csv(path: str | os.PathLike) -> dict[str, DeviationLabel]:
    """``trial_id`` (or ``trial``) -> label from a manifest with columns dx, dy, dyaw
    (m, m, rad; empty = 0). Raises :class:`DiagnosisError` naming the file and line."""
    import csv

    path = Path(path)
    try:
        fh = path.open(newline="", encoding="utf-8")
    except OSError as exc:
        raise DiagnosisError(f"{path}: cannot read labels ({exc.strerror})") from None
    out: dict[str, DeviationLabel] = {}
    with fh:
        reader = csv.DictReader(fh)
        cols = set(reader.fieldnames or ())
        key = "trial_id" if "trial_id" in cols else "trial" if "trial" in cols else None
        missing = {"dx", "dy", "dyaw"} - cols
        if key is None or missing:
            need = sorted(missing | ({"trial_id"} if key is None else set()))
            raise DiagnosisError(f"{path}:1: missing column(s) {', '.join(need)}")
        for lineno, row in enumerate(reader, 2):
            try:
                vals = [float(row[c]) if (row[c] or "").strip() else 0.0
                        for c in ("dx", "dy", "dyaw")]
            except ValueError:
                raise DiagnosisError(f"{path}:{lineno}: dx/dy/dyaw must be numbers") from None
            if not all(math.isfinite(v) for v in vals):
                raise DiagnosisError(f"{path}:{lineno}: non-finite dx/dy/dyaw")
            out[row[key]] = DeviationLabel(*vals)
    return out


def label_from_trial_json(folder: str | os.PathLike) -> DeviationLabel | None:
    """The deviation a snapsense trial folder recorded in ``trial.json`` (None if absent)."""
    p = Path(folder) / "trial.json"
    if not p.is_file():
        return None
    try:
        dev = json.loads(p.read_text()).get("deviations") or {}
        return DeviationLabel(float(dev.get("dx_m", 0.0)), float(dev.get("dy_m", 0.0)),
                              float(dev.get("dyaw_rad", 0.0)))
    except (ValueError, AttributeError, TypeError):
        raise DiagnosisError(f"{p}: malformed deviations") from None


# ---- features ------------------------------------------------------------------------------


@dataclass(frozen=True)
class DiagnosisInput:
    """What the diagnoser reads of one trial: the taxonomy matrices, the wrench log
    (time s (n,), wrench (n, 6) N / N·m in the log's frame) and the pRCBHT beliefs per
    verified state (None when not computed)."""

    name: str
    matrices: TaxonomyMatrices
    time_s: np.ndarray
    wrench: np.ndarray
    beliefs: Mapping[str, float] | None = None


def prepare_input(trial: Any, prcbht: Any | None = None) -> DiagnosisInput:
    """A :class:`DiagnosisInput` from a trial folder or a :class:`rcbht.trial.Trial`
    (runs the taxonomy; with ``prcbht`` a fitted :class:`rcbht.prcbht.PRCBHT`, its beliefs)."""
    from rcbht.features import matrices_from_taxonomy
    from rcbht.taxonomy import analyze
    from rcbht.trial import Trial, read_trial

    if not isinstance(trial, Trial):
        trial = read_trial(trial)
    tax = analyze(trial)
    mats = matrices_from_taxonomy(tax, trial.state_times_s, trial.t_end_s, trial.name)
    beliefs = None
    if prcbht is not None:
        from rcbht.state_llbs import LLBTrial

        llb = LLBTrial(trial.name, {a: np.asarray(tax.axes[a].llbs, float) for a in AXES},
                       tuple(float(v) for v in trial.state_times_s), float(trial.t_end_s))
        probs = prcbht.predict_proba(llb)
        beliefs = {s: float(probs.get(s) or 0.0) for s in BELIEF_STATES}
    return DiagnosisInput(trial.name, mats, np.asarray(trial.time_s), np.asarray(trial.wrench),
                          beliefs)


def diagnosis_feature_names(use_beliefs: bool = True) -> list[str]:
    names = _taxonomy_names()
    names += [f"Approach.{axis}.contact_shift" for axis in AXES]
    for state in DIAGNOSED_STATES:
        for axis in AXES:
            names += [f"{state}.{axis}.contact_mean", f"{state}.{axis}.contact_extreme"]
    if use_beliefs:
        names += [f"{s}.prcbht_belief" for s in BELIEF_STATES]
    return names


def _window(time_s: np.ndarray, wrench: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return wrench[(time_s >= lo) & (time_s <= hi)]


def _signature(time_s: np.ndarray, wrench: np.ndarray, windows: Sequence) -> list[float]:
    """Contact signature (see the module docstring), in diagnosis_feature_names order."""
    app = windows[0]
    n = len(AXES)
    if not app.reached:
        return [0.0] * (n + 2 * n * len(DIAGNOSED_STATES))
    t_app = time_s[(time_s >= app.start_s) & (time_s <= app.end_s)]
    w_app = _window(time_s, wrench, app.start_s, app.end_s)
    if w_app.shape[0] < 2:
        return [0.0] * (n + 2 * n * len(DIAGNOSED_STATES))
    base = w_app[t_app <= t_app[0] + SIGNATURE_WINDOW_S].mean(axis=0)
    last = w_app[t_app >= t_app[-1] - SIGNATURE_WINDOW_S].mean(axis=0)
    out = [float(v) for v in last - base]
    for win in windows[: len(DIAGNOSED_STATES)]:
        w = _window(time_s, wrench, win.start_s, win.end_s) if win.reached else wrench[:0]
        if w.shape[0] == 0:
            out += [0.0] * (2 * n)
            continue
        rel = w - base
        mean = rel.mean(axis=0)
        k = np.argmax(np.abs(rel), axis=0)
        extreme = rel[k, np.arange(n)]
        for j in range(n):
            out += [float(mean[j]), float(extreme[j])]
    return out


_EXTRACTOR = FeatureExtractor()


def _taxonomy_names() -> list[str]:
    return [f"{state}.{axis}.{f}" for state in DIAGNOSED_STATES for axis in AXES
            for f in TAXONOMY_FEATURES]


def _taxonomy_index() -> np.ndarray:
    full = {n: i for i, n in enumerate(feature_names(include_prcbht=False))}
    return np.asarray([full[n] for n in _taxonomy_names()])


def diagnosis_features(item: DiagnosisInput, use_beliefs: bool = True) -> np.ndarray:
    """The feature vector of one trial, in :func:`diagnosis_feature_names` order."""
    full = _EXTRACTOR.transform_states(item.matrices, n_states=len(DIAGNOSED_STATES))
    vec = list(full[_taxonomy_index()])
    windows = state_windows(item.matrices.state_times_s, item.matrices.t_end_s)
    vec += _signature(np.asarray(item.time_s, float), np.asarray(item.wrench, float), windows)
    if use_beliefs:
        b = item.beliefs or {}
        vec += [float(b.get(s, 0.0)) for s in BELIEF_STATES]
    return np.nan_to_num(np.asarray(vec, float), nan=0.0, posinf=0.0, neginf=0.0)


# ---- the model -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Diagnosis:
    """One trial's diagnosis. ``magnitude`` and ``magnitude_sigma`` in ``unit`` (m or rad);
    ``deviation`` the signed estimate as (dx m, dy m, dyaw rad), zero outside the type;
    ``contributions`` the largest (feature, contribution to the chosen type's logit)."""

    trial: str
    type: str
    probabilities: dict[str, float]
    sign: int
    sign_probability: float
    magnitude: float
    magnitude_sigma: float
    unit: str
    contributions: list[tuple[str, float]]

    @property
    def confidence(self) -> float:
        """Probability that type and sign are both right (independence assumed)."""
        return self.probabilities[self.type] * self.sign_probability

    @property
    def deviation(self) -> tuple[float, float, float]:
        v = self.sign * self.magnitude
        return (v if self.type == "x" else 0.0, v if self.type == "y" else 0.0,
                v if self.type == "yaw" else 0.0)

    def to_json(self) -> dict:
        dx, dy, dyaw = self.deviation
        return {"trial": self.trial, "type": self.type,
                "probability": {k: round(v, 6) for k, v in self.probabilities.items()},
                "sign": self.sign, "sign_probability": round(self.sign_probability, 6),
                "magnitude": self.magnitude, "magnitude_sigma": self.magnitude_sigma,
                "unit": self.unit, "confidence": round(self.confidence, 6),
                "deviation": {"dx_m": dx, "dy_m": dy, "dyaw_rad": dyaw},
                "contributions": [[n, round(c, 6)] for n, c in self.contributions]}


_THREADPOOLS = None


def _single_thread():
    """BLAS/OpenMP limited to one thread: the fits are tiny, and on a busy machine threaded
    BLAS spins (about 10x slower measured on 2 shared cores)."""
    global _THREADPOOLS
    if _THREADPOOLS is None:  # scanning the loaded libraries is slow: once
        from threadpoolctl import ThreadpoolController

        _THREADPOOLS = ThreadpoolController()
    return _THREADPOOLS.limit(limits=1)


def _standardise(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mean = X.mean(axis=0)
    scale = X.std(axis=0)
    scale[scale < 1e-12] = 1.0
    return mean, scale


def _softmax(z: np.ndarray) -> np.ndarray:
    z = z - z.max(axis=1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=1, keepdims=True)


def _fit_temperature(logits: np.ndarray, y: np.ndarray) -> float:
    """Temperature minimising the log-loss of softmax(logits / T) (grid, then refine)."""
    from scipy.optimize import minimize_scalar

    def nll(log_t: float) -> float:
        p = _softmax(logits / math.exp(log_t))
        return float(-np.log(np.clip(p[np.arange(len(y)), y], 1e-12, None)).mean())

    res = minimize_scalar(nll, bounds=(-3.0, 4.0), method="bounded")
    return float(math.exp(res.x))


def _group_splits(groups: np.ndarray, n_splits: int, seed: int) -> list[tuple[np.ndarray,
                                                                               np.ndarray]]:
    from sklearn.model_selection import GroupKFold

    n_groups = len(set(groups.tolist()))
    k = min(n_splits, n_groups)
    if k < 2:
        return []
    rng = np.random.default_rng(seed)
    uniq = sorted(set(groups.tolist()))
    perm = {g: i for i, g in enumerate(rng.permutation(len(uniq)))}
    coded = np.asarray([perm[uniq.index(g)] for g in groups])
    return list(GroupKFold(n_splits=k).split(np.zeros(len(groups)), groups=coded))


class DeviationDiagnoser:
    """Calibrated linear diagnosis of the approach deviation (see the module docstring).

    Hyper-parameters: ``C`` (inverse L2 strength of the logistic models), ``alpha`` (ridge
    strength of the magnitude models), ``use_beliefs`` (pRCBHT beliefs as features),
    ``cv_folds`` (grouped folds for calibration and the magnitude uncertainty), ``seed``.
    Learned state ends in ``_``.
    """

    def __init__(self, C: float = 0.01, alpha: float = 10.0, use_beliefs: bool = True,
                 cv_folds: int = 5, seed: int = 0):
        self.C = C
        self.alpha = alpha
        self.use_beliefs = use_beliefs
        self.cv_folds = cv_folds
        self.seed = seed

    # -- fitting ---------------------------------------------------------------------------
    def _fit_core(self, X: np.ndarray, labels: Sequence[DeviationLabel]) -> dict:
        from sklearn.linear_model import LogisticRegression, Ridge

        mean, scale = _standardise(X)
        Z = (X - mean) / scale
        types = np.asarray([DEVIATION_TYPES.index(lb.dominant_type) for lb in labels])
        present = sorted(set(types.tolist()))
        if len(present) < 2:
            raise DiagnosisError("diagnose-train: the training trials show fewer than two "
                                 "deviation types")
        lr = LogisticRegression(C=self.C, max_iter=5000)
        lr.fit(Z, types)
        coef = np.zeros((len(DEVIATION_TYPES), Z.shape[1]))
        icpt = np.full(len(DEVIATION_TYPES), -30.0)  # a type never seen: never predicted
        if len(present) == 2:  # binary LR: one row, for classes_[1]
            coef[present[1]], icpt[present[1]] = lr.coef_[0], lr.intercept_[0]
            icpt[present[0]] = 0.0
        else:
            for row, cls in enumerate(lr.classes_):
                coef[cls], icpt[cls] = lr.coef_[row], lr.intercept_[row]
        sign_models: dict[str, dict] = {}
        mag_models: dict[str, dict] = {}
        for ti, kind in enumerate(DEVIATION_TYPES):
            sel = types == ti
            if not sel.any():
                continue
            signs = np.asarray([1 if labels[i].component(kind) > 0 else -1
                                for i in np.flatnonzero(sel)])
            if len(set(signs.tolist())) == 1:
                sign_models[kind] = {"constant": int(signs[0])}
            else:
                slr = LogisticRegression(C=self.C, max_iter=5000).fit(Z[sel], signs)
                sign_models[kind] = {"coef": slr.coef_[0].tolist(),
                                     "intercept": float(slr.intercept_[0])}
            mags = np.asarray([abs(labels[i].component(kind)) for i in np.flatnonzero(sel)])
            rr = Ridge(alpha=self.alpha).fit(Z[sel], mags / TYPE_SCALES[kind])
            mag_models[kind] = {"coef": rr.coef_.tolist(), "intercept": float(rr.intercept_),
                                "n": int(sel.sum()), "mean": float(mags.mean())}
        return {"mean": mean.tolist(), "scale": scale.tolist(), "type_coef": coef.tolist(),
                "type_intercept": icpt.tolist(), "temperature": 1.0, "sign": sign_models,
                "magnitude": mag_models}

    def fit(self, X: np.ndarray, labels: Sequence[DeviationLabel],
            groups: Sequence[str] | None = None, names: Sequence[str] | None = None
            ) -> DeviationDiagnoser:
        with _single_thread():
            return self._fit(X, labels, groups, names)

    def _fit(self, X: np.ndarray, labels: Sequence[DeviationLabel],
             groups: Sequence[str] | None, names: Sequence[str] | None
             ) -> DeviationDiagnoser:
        """Fit on feature rows ``X`` (see :func:`diagnosis_features`) and their labels; every
        label must carry a deviation. ``groups`` (default: the offsets) keep repeats of one
        deviation in one fold for calibration and the uncertainty."""
        X = np.asarray(X, float)
        labels = list(labels)
        if X.ndim != 2 or X.shape[0] != len(labels):
            raise DiagnosisError(f"fit: X has shape {X.shape}, {len(labels)} labels")
        if any(lb.is_zero for lb in labels):
            raise DiagnosisError("fit: every training trial needs a non-zero deviation")
        groups_arr = np.asarray(list(groups) if groups is not None
                                else [lb.group_key() for lb in labels])
        core = self._fit_core(X, labels)
        # Out-of-fold scores for the temperature and the magnitude uncertainty.
        splits = _group_splits(groups_arr, self.cv_folds, self.seed)
        oof_logits = np.zeros((len(labels), len(DEVIATION_TYPES)))
        oof_mag = np.full(len(labels), np.nan)
        oof_ok = np.zeros(len(labels), bool)
        for train, test in splits:
            try:
                part = self._fit_core(X[train], [labels[i] for i in train])
            except DiagnosisError:
                continue
            oof_logits[test] = _logits(part, X[test])
            for i in test:
                kind = labels[i].dominant_type
                if kind in part["magnitude"]:
                    oof_mag[i] = _magnitude(part, kind, X[i])
            oof_ok[test] = True
        y = np.asarray([DEVIATION_TYPES.index(lb.dominant_type) for lb in labels])
        if oof_ok.sum() >= 5:
            core["temperature"] = _fit_temperature(oof_logits[oof_ok], y[oof_ok])
        sigma = {}
        for kind in core["magnitude"]:
            sel = np.asarray([lb.dominant_type == kind for lb in labels]) & np.isfinite(oof_mag)
            true = np.asarray([labels[i].magnitude for i in np.flatnonzero(sel)])
            if sel.sum() >= 3:
                sigma[kind] = float(np.sqrt(np.mean((oof_mag[sel] - true) ** 2)))
            else:
                mags = np.asarray([lb.magnitude for lb in labels if lb.dominant_type == kind])
                sigma[kind] = float(mags.std()) if mags.size > 1 else TYPE_SCALES[kind] / 2
        for kind, s in sigma.items():
            core["magnitude"][kind]["sigma"] = s
        self.model_ = core
        self.feature_names_ = list(names) if names is not None else diagnosis_feature_names(
            self.use_beliefs)
        if len(self.feature_names_) != X.shape[1]:
            raise DiagnosisError(f"fit: {len(self.feature_names_)} names for {X.shape[1]} "
                                 "features")
        self.training_ = {"n_trials": len(labels),
                          "types": {k: int((y == i).sum()) for i, k in
                                    enumerate(DEVIATION_TYPES)},
                          "cv_folds": len(splits),
                          "oof_type_accuracy": float((oof_logits[oof_ok].argmax(1)
                                                      == y[oof_ok]).mean())
                          if oof_ok.any() else None}
        return self

    # -- prediction ------------------------------------------------------------------------
    def _check(self) -> None:
        if not hasattr(self, "model_"):
            raise DiagnosisError("the diagnoser is not fitted")

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        """(n, 3) calibrated probabilities of x, y, yaw."""
        self._check()
        X = np.atleast_2d(np.asarray(X, float))
        return _softmax(_logits(self.model_, X) / self.model_["temperature"])

    def predict(self, X: np.ndarray) -> list[str]:
        return [DEVIATION_TYPES[i] for i in self.predict_proba(X).argmax(axis=1)]

    def diagnose_vector(self, x: np.ndarray, name: str = "", n_contributions: int = 5
                        ) -> Diagnosis:
        self._check()
        m = self.model_
        x = np.asarray(x, float).ravel()
        if x.shape[0] != len(m["mean"]):
            raise DiagnosisError(f"{name or 'trial'}: {x.shape[0]} features, the model "
                                 f"expects {len(m['mean'])}")
        p = self.predict_proba(x[None])[0]
        ti = int(p.argmax())
        kind = DEVIATION_TYPES[ti]
        z = (x - np.asarray(m["mean"])) / np.asarray(m["scale"])
        sm = m["sign"].get(kind, {"constant": 1})
        if "constant" in sm:
            sign, p_sign = int(sm["constant"]), 1.0
        else:
            s = float(np.dot(sm["coef"], z) + sm["intercept"])
            p_pos = 1.0 / (1.0 + math.exp(-s))
            sign, p_sign = (1, p_pos) if p_pos >= 0.5 else (-1, 1.0 - p_pos)
        mag_model = m["magnitude"].get(kind)
        if mag_model is None:
            mag, sigma = TYPE_SCALES[kind] / 2, TYPE_SCALES[kind] / 2
        else:
            mag = max(_magnitude(m, kind, x), 0.0)
            sigma = float(mag_model["sigma"])
        contrib = np.asarray(m["type_coef"][ti]) * z / m["temperature"]
        order = np.argsort(-np.abs(contrib))[:n_contributions]
        return Diagnosis(trial=name, type=kind,
                         probabilities={k: float(v) for k, v in zip(DEVIATION_TYPES, p,
                                                                     strict=True)},
                         sign=sign, sign_probability=float(p_sign), magnitude=float(mag),
                         magnitude_sigma=sigma, unit=TYPE_UNITS[kind],
                         contributions=[(self.feature_names_[i], float(contrib[i]))
                                        for i in order])

    def diagnose(self, item: DiagnosisInput) -> Diagnosis:
        """Diagnose one prepared trial."""
        return self.diagnose_vector(diagnosis_features(item, self.use_beliefs), item.name)

    # -- persistence -----------------------------------------------------------------------
    def to_json(self) -> dict:
        self._check()
        return {"format": FORMAT_NAME, "format_version": FORMAT_VERSION,
                "params": {"C": self.C, "alpha": self.alpha, "use_beliefs": self.use_beliefs,
                           "cv_folds": self.cv_folds, "seed": self.seed},
                "types": list(DEVIATION_TYPES), "type_scales": dict(TYPE_SCALES),
                "feature_names": self.feature_names_, "model": self.model_,
                "training": self.training_}

    def save(self, path: str | os.PathLike) -> Path:
        """Write plain JSON (temporary file, then rename)."""
        return write_json_atomic(path, self.to_json())

    @classmethod
    def from_json(cls, data: Mapping, source: str = "model") -> DeviationDiagnoser:
        if not isinstance(data, Mapping) or data.get("format") != FORMAT_NAME:
            raise DiagnosisError(f"{source}: not a {FORMAT_NAME} model file")
        if data.get("format_version") != FORMAT_VERSION:
            raise DiagnosisError(f"{source}: format_version {data.get('format_version')!r} "
                                 f"(this code reads {FORMAT_VERSION})")
        try:
            obj = cls(**data["params"])
            obj.model_ = dict(data["model"])
            obj.feature_names_ = list(data["feature_names"])
            obj.training_ = dict(data.get("training") or {})
            n = len(obj.model_["mean"])
            if len(obj.feature_names_) != n or len(obj.model_["type_coef"][0]) != n:
                raise ValueError("feature count mismatch")
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise DiagnosisError(f"{source}: malformed diagnoser model ({exc})") from None
        return obj

    @classmethod
    def load(cls, path: str | os.PathLike) -> DeviationDiagnoser:
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise DiagnosisError(f"{path}: cannot read model JSON ({exc})") from None
        return cls.from_json(data, str(path))


# ---- evaluation ----------------------------------------------------------------------------


def cross_validate(X: np.ndarray, labels: Sequence[DeviationLabel], groups: Sequence[str],
                   n_splits: int = 5, seed: int = 0, names: Sequence[str] | None = None,
                   **params: Any) -> dict:
    """Grouped k-fold evaluation (no deviation in both a training and a test fold).

    Returns the held-out figures: ``type_accuracy`` (dominant type), ``sign_accuracy`` (sign of
    the true dominant component, over trials whose type was right), ``median_abs_error`` per
    type (m or rad, type right), the same for single-component trials (``single_*``),
    ``coverage_1sigma`` (share of |error| <= sigma) and the per-trial predictions.
    """
    X = np.asarray(X, float)
    labels = list(labels)
    groups_arr = np.asarray(list(groups))
    splits = _group_splits(groups_arr, n_splits, seed)
    if not splits:
        raise DiagnosisError("cross-validation needs at least two deviation groups")
    preds: list[Diagnosis | None] = [None] * len(labels)
    for train, test in splits:
        model = DeviationDiagnoser(seed=seed, **params).fit(
            X[train], [labels[i] for i in train], groups_arr[train], names)
        for i in test:
            preds[i] = model.diagnose_vector(X[i], str(i))
    rows = []
    for lb, d in zip(labels, preds, strict=True):
        assert d is not None
        true_kind = lb.dominant_type
        rows.append({"true_type": true_kind, "type": d.type,
                     "type_ok": d.type == true_kind, "single": lb.n_components == 1,
                     "true_sign": lb.sign, "sign": d.sign, "sign_ok": d.sign == lb.sign,
                     "true_magnitude": lb.magnitude, "magnitude": d.magnitude,
                     "sigma": d.magnitude_sigma, "confidence": d.confidence,
                     "probability": d.probabilities})

    def figures(sub: list[dict]) -> dict:
        ok = [r for r in sub if r["type_ok"]]
        err = {k: [abs(r["magnitude"] - r["true_magnitude"]) for r in ok if r["type"] == k]
               for k in DEVIATION_TYPES}
        return {
            "n": len(sub),
            "type_accuracy": float(np.mean([r["type_ok"] for r in sub])) if sub else None,
            "sign_accuracy": float(np.mean([r["sign_ok"] for r in ok])) if ok else None,
            "median_abs_error": {k: float(np.median(v)) if v else None
                                 for k, v in err.items()},
            "coverage_1sigma": float(np.mean([abs(r["magnitude"] - r["true_magnitude"])
                                              <= r["sigma"] for r in ok])) if ok else None,
            "per_type": {k: {"n": sum(r["true_type"] == k for r in sub),
                             "recall": float(np.mean([r["type_ok"] for r in sub
                                                      if r["true_type"] == k]))
                             if any(r["true_type"] == k for r in sub) else None}
                         for k in DEVIATION_TYPES},
        }

    return {"folds": len(splits), "all": figures(rows),
            "single": figures([r for r in rows if r["single"]]), "rows": rows}


def _logits(model: Mapping, X: np.ndarray) -> np.ndarray:
    Z = (np.atleast_2d(X) - np.asarray(model["mean"])) / np.asarray(model["scale"])
    return Z @ np.asarray(model["type_coef"]).T + np.asarray(model["type_intercept"])


def _magnitude(model: Mapping, kind: str, x: np.ndarray) -> float:
    mm = model["magnitude"][kind]
    z = (np.asarray(x, float) - np.asarray(model["mean"])) / np.asarray(model["scale"])
    return float((np.dot(mm["coef"], z) + mm["intercept"]) * TYPE_SCALES[kind])


__all__ = [
    "DEVIATION_TYPES", "FORMAT_NAME", "FORMAT_VERSION", "TYPE_SCALES", "DeviationDiagnoser",
    "DeviationLabel", "Diagnosis", "DiagnosisError", "DiagnosisInput", "cross_validate",
    "diagnosis_feature_names",
    "diagnosis_features", "label_from_trial_json", "parse_deviation_name", "prepare_input",
    "read_labels_csv",
]
