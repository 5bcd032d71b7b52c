"""Deviation diagnosis: which approach deviation made a snap assembly fail (issue 11).

From one trial's wrench log and state times, :class:`DeviationDiagnoser` estimates the
deviation of the approach target that caused the failure:

* its **type** — ``x``, ``y`` or ``yaw`` (the authors' failure cases, ``pivot.md`` §7), with a
  calibrated probability per type;
* its **sign** (+1 / −1) with a probability;
* its **magnitude** (m for x and y, rad for yaw) with a one-sigma uncertainty;
* and the joint estimate of all three components (dx, dy, dyaw) with their uncertainties.

A trial's deviation may combine several components (the authors' generator draws each with
probability ½). Its *type* is then the **dominant** component: the one with the largest
magnitude relative to the generator's range (:data:`TYPE_SCALES`: x 20 mm, y 10 mm, yaw
0.5 rad), so that "dominant" does not depend on units.

**Why the wrench carries the offset** (``pivot.md`` §7, §8). The deviation is blended into
the approach target over the last waypoint segment (2.51 s to 4.50 s after the Approach
starts, in the authors' generator and in our profile ``paper``). While the part still moves
in free space, the sensed wrench is the load of the carried part: its weight seen in the
tilted sensor frame plus its inertia along the trajectory. A deviated target changes both —
a yaw offset turns the weight's projection (Fy, Mz in the authors' tool frame), a position
offset changes the path and the arm's posture — smoothly and, to first order, linearly in the
offset. At first contact the offset then decides *when* the part touches. So the features
are the **wrench signature** of that segment (:class:`SignatureSpec`):

* per axis and per 0.1 s bin of the segment, the mean wrench relative to its mean over the
  0.2 s just before the segment starts (N, N·m, in the log's frame), read only in free space
  (up to 0.05 s before the first contact, |ΔF| > 0.5 N) and held at its last free-space value
  afterwards (the contact forces are larger and far less regular than the signature);
* the contact delay: first contact time minus the segment start (s).

Optionally the taxonomy features of the Approach, Rotation and Snap windows
(:mod:`rcbht.features`, ``taxonomy=True``) and the pRCBHT beliefs (``use_beliefs=True``) are
appended; measured on both data sets they lower the accuracy or add nothing
(``docs/accuracy.md``), so they are off by default. The signature is specific to the
simulator that made the logs: fit the model on logs of the same physics.

The model is small and explainable, linear on standardised features:

* one **ridge regressor** of the three components, normalised by :data:`TYPE_SCALES`; its
  strength ``alpha`` is chosen by grouped cross-validation inside the training set (repeats of
  one deviation never straddle folds);
* the diagnosed type is the component with the largest normalised |estimate|, its sign that
  estimate's sign, its magnitude the |estimate|; the type probabilities are a softmax of the
  normalised |estimates| with a temperature fitted on the out-of-fold type log-loss; the sign
  probability and the magnitude's sigma come from each component's out-of-fold error
  (:func:`robust_sigma`; a Gaussian reading of the estimate);
* a diagnosis lists its largest feature contributions to the diagnosed component.

Persistence is plain JSON (``format`` :data:`FORMAT_NAME`, ``format_version``
:data:`FORMAT_VERSION`); the scikit-learn objects are not pickled.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rcbht.features import AXES, FeatureExtractor, TaxonomyMatrices, feature_names
from rcbht.writers import write_json_atomic

FORMAT_NAME = "snapsense.rcbht.DeviationDiagnoser"
FORMAT_VERSION = 2
DEVIATION_TYPES: tuple[str, ...] = ("x", "y", "yaw")
TYPE_SCALES: dict[str, float] = {"x": 0.02, "y": 0.01, "yaw": 0.5}
"""Range of each component in the authors' generator (m, m, rad; pivot.md §7)."""
TYPE_UNITS: dict[str, str] = {"x": "m", "y": "m", "yaw": "rad"}
COMPONENT_KEYS: tuple[str, ...] = ("dx_m", "dy_m", "dyaw_rad")
DIAGNOSED_STATES: tuple[str, ...] = ("Approach", "Rotation", "Snap")
TAXONOMY_FEATURES: tuple[str, ...] = (
    "llb_share_FX", "llb_share_CT", "llb_share_PS", "llb_share_PL", "llb_share_AL",
    "llb_share_SH", "ct_count", "ct_amp_max", "llb_amp_mean", "mc_avg_mean", "mc_amp_max",
    "prim_mean", "prim_max", "prim_min", "prim_range", "prim_grad_absmax", "pimp_count",
    "nimp_count",
)
"""Per-state, per-axis features of :mod:`rcbht.features` of the optional taxonomy block."""
BELIEF_STATES: tuple[str, ...] = ("Rotation", "Snap", "Mating")
ALPHA_GRID: tuple[float, ...] = (0.3, 1.0, 3.0, 10.0, 30.0, 100.0)
"""Ridge strengths tried by the inner grouped cross-validation when ``alpha`` is None."""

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


# ---- the wrench signature ------------------------------------------------------------------


@dataclass(frozen=True)
class SignatureSpec:
    """Where the wrench signature is read; times in s after the Approach starts.

    ``start_s`` / ``stop_s`` bound the blended waypoint segment (pivot.md §7: 2.51 s to
    4.50 s), cut into bins of ``step_s``; the baseline is the mean over the ``baseline_s``
    before ``start_s``; first contact is the first sample after ``start_s`` whose force
    differs from the baseline by more than ``contact_threshold_n`` (N) on some axis. Free
    space ends ``contact_guard_s`` before that (the force already rises below the
    threshold), and a bin less than half in free space holds the previous bin's value.
    """

    start_s: float = 2.5
    stop_s: float = 4.5
    step_s: float = 0.1
    baseline_s: float = 0.2
    contact_threshold_n: float = 0.5
    contact_guard_s: float = 0.05

    def __post_init__(self) -> None:
        for name in ("step_s", "baseline_s", "contact_threshold_n"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise DiagnosisError(f"signature {name} must be positive, got {v!r}")
        if not (math.isfinite(self.contact_guard_s) and self.contact_guard_s >= 0):
            raise DiagnosisError(f"signature contact_guard_s must be >= 0, got "
                                 f"{self.contact_guard_s!r}")
        if not (math.isfinite(self.start_s) and math.isfinite(self.stop_s)
                and self.stop_s > self.start_s and self.start_s >= self.baseline_s):
            raise DiagnosisError(f"signature window [{self.start_s}, {self.stop_s}] s must "
                                 "be increasing and leave room for the baseline")

    @property
    def n_bins(self) -> int:
        return max(1, int(round((self.stop_s - self.start_s) / self.step_s)))

    def bin_starts_s(self) -> np.ndarray:
        return self.start_s + self.step_s * np.arange(self.n_bins)

    def feature_names(self) -> list[str]:
        names = [f"signature.{axis}.t{t:.2f}" for t in self.bin_starts_s() for axis in AXES]
        return names + ["signature.contact_delay_s"]


@dataclass(frozen=True)
class Signature:
    """One trial's signature: ``features`` in :meth:`SignatureSpec.feature_names` order;
    ``contact_s`` the first contact (absolute log time, None if none); ``readable`` False when
    the log ends before the baseline is complete (nothing to read)."""

    features: np.ndarray
    contact_s: float | None
    readable: bool


def wrench_signature(time_s: np.ndarray, wrench: np.ndarray, approach_start_s: float,
                     spec: SignatureSpec = SignatureSpec()) -> Signature:
    """The wrench signature of one log (time s (n,), wrench (n, 6) N / N·m, any frame)."""
    # times relative to the window start, bins by index: the same samples fall in the same
    # bins wherever the Approach starts in the log (no float-edge flips)
    rel = np.asarray(time_s, float) - (approach_start_s + spec.start_s)
    w = np.asarray(wrench, float)
    n_bins = spec.n_bins
    eps = 1e-6 * spec.step_s
    base_sel = (rel >= -spec.baseline_s - eps) & (rel <= eps)
    if rel.size == 0 or rel[-1] < -eps or base_sel.sum() < 2:
        return Signature(np.zeros(6 * n_bins + 1), None, False)
    base = w[base_sel].mean(axis=0)
    touching = np.abs(w[:, :3] - base[:3]).max(axis=1) > spec.contact_threshold_n
    hits = np.flatnonzero((rel > eps) & touching)
    contact_rel = float(rel[hits[0]]) if hits.size else None
    span = spec.stop_s - spec.start_s
    free_end = min(contact_rel - spec.contact_guard_s if contact_rel is not None else math.inf,
                   span)
    index = np.floor(rel / spec.step_s + 1e-6).astype(int)
    period = float(np.median(np.diff(rel))) if rel.size > 1 else spec.step_s
    min_samples = max(1, int(math.ceil(0.5 * spec.step_s / max(period, 1e-9) - 1e-6)))
    out = np.zeros(6 * n_bins + 1)
    last = np.zeros(6)
    for b in range(n_bins):
        sel = (index == b) & (rel < free_end - eps)
        if sel.sum() >= min_samples:
            last = w[sel].mean(axis=0) - base
        out[6 * b: 6 * b + 6] = last
    # no contact before the log ends: the delay is at least what was seen
    seen = contact_rel if contact_rel is not None else float(rel[-1])
    out[-1] = min(seen, span)
    contact = None if contact_rel is None else float(np.asarray(time_s, float)[hits[0]])
    return Signature(out, contact, True)


# ---- inputs --------------------------------------------------------------------------------


@dataclass(frozen=True)
class DiagnosisInput:
    """What the diagnoser reads of one trial: the wrench log (time s (n,), wrench (n, 6)
    N / N·m in the log's frame), the taxonomy matrices (None when not computed), the pRCBHT
    beliefs per verified state (None when not computed) and the Approach start (s; None: the
    first state time, else the first sample)."""

    name: str
    matrices: TaxonomyMatrices | None
    time_s: np.ndarray
    wrench: np.ndarray
    beliefs: Mapping[str, float] | None = None
    approach_start_s: float | None = None

    @property
    def approach_start(self) -> float:
        if self.approach_start_s is not None:
            return float(self.approach_start_s)
        if self.matrices is not None and len(self.matrices.state_times_s):
            return float(self.matrices.state_times_s[0])
        return float(self.time_s[0]) if len(self.time_s) else 0.0


def prepare_input(trial: Any, prcbht: Any | None = None, taxonomy: bool = True,
                  approach_start_s: float | None = None) -> DiagnosisInput:
    """A :class:`DiagnosisInput` from a trial folder or a :class:`rcbht.trial.Trial`.

    ``taxonomy`` runs the taxonomy (needed by models with ``taxonomy=True`` and for the
    beliefs; the default signature model does not need it: pass ``model.needs_taxonomy``);
    with ``prcbht`` a fitted :class:`rcbht.prcbht.PRCBHT`, its beliefs are added.
    ``approach_start_s``: where the diagnosed Approach starts in this log (default: the state
    file's first time), e.g. a retry's Approach inside one long log.
    """
    from rcbht.trial import Trial, read_trial

    if not isinstance(trial, Trial):
        trial = read_trial(trial)
    mats = None
    beliefs = None
    if taxonomy or prcbht is not None:
        from rcbht.features import matrices_from_taxonomy
        from rcbht.taxonomy import analyze

        tax = analyze(trial)
        mats = matrices_from_taxonomy(tax, trial.state_times_s, trial.t_end_s, trial.name)
        if prcbht is not None:
            from rcbht.state_llbs import LLBTrial

            llb = LLBTrial(trial.name, {a: np.asarray(tax.axes[a].llbs, float) for a in AXES},
                           tuple(float(v) for v in trial.state_times_s), float(trial.t_end_s))
            probs = prcbht.predict_proba(llb)
            beliefs = {s: float(probs.get(s) or 0.0) for s in BELIEF_STATES}
    start = approach_start_s
    if start is None and trial.state_times_s:
        start = float(trial.state_times_s[0])
    return DiagnosisInput(trial.name, mats, np.asarray(trial.time_s), np.asarray(trial.wrench),
                          beliefs, start)


_EXTRACTOR = FeatureExtractor()


def _taxonomy_names() -> list[str]:
    return [f"{state}.{axis}.{f}" for state in DIAGNOSED_STATES for axis in AXES
            for f in TAXONOMY_FEATURES]


def _taxonomy_index() -> np.ndarray:
    full = {n: i for i, n in enumerate(feature_names(include_prcbht=False))}
    return np.asarray([full[n] for n in _taxonomy_names()])


def _taxonomy_block(item: DiagnosisInput) -> np.ndarray:
    if item.matrices is None:
        raise DiagnosisError(f"{item.name or 'trial'}: the model reads taxonomy features; "
                             "prepare the input with taxonomy=True")
    full = _EXTRACTOR.transform_states(item.matrices, n_states=len(DIAGNOSED_STATES))
    return np.asarray(full[_taxonomy_index()], float)


# ---- probabilities -------------------------------------------------------------------------


def type_probabilities(estimate: np.ndarray, temperature: float) -> np.ndarray:
    """(n, 3) type probabilities: softmax of the normalised |estimates| / temperature.

    The diagnosed type is the largest normalised |component| (the probabilities keep that
    order); the temperature is fitted on out-of-fold estimates (:func:`fit_temperature`)."""
    z = np.abs(np.atleast_2d(np.asarray(estimate, float))) / temperature
    z = z - z.max(axis=1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=1, keepdims=True)


def fit_temperature(estimate: np.ndarray, y_type: np.ndarray) -> float:
    """The temperature minimising the type log-loss of out-of-fold normalised estimates."""
    from scipy.optimize import minimize_scalar

    rows = np.arange(len(y_type))

    def nll(log_t: float) -> float:
        p = type_probabilities(estimate, math.exp(log_t))
        return float(-np.log(np.clip(p[rows, y_type], 1e-12, None)).mean())

    res = minimize_scalar(nll, bounds=(math.log(1e-3), math.log(10.0)), method="bounded",
                          options={"xatol": 1e-4})
    return float(math.exp(res.x))


def sign_probability(estimate: float, sigma: float) -> float:
    """P(the component has the estimate's sign) for a Gaussian estimate with ``sigma``."""
    from scipy.stats import norm

    return float(norm.cdf(abs(estimate) / max(sigma, 1e-12)))


def robust_sigma(residuals: np.ndarray, y_type: np.ndarray | None = None) -> np.ndarray:
    """Per component, the 68.27 % quantile of |out-of-fold residual| (the one-sigma radius
    of a Gaussian, without letting a few badly extrapolated trials inflate it), over the
    trials whose dominant type is that component when there are at least 3 of them (the
    magnitude it qualifies is reported for those), else over all."""
    r = np.abs(np.asarray(residuals, float))
    out = np.quantile(r, 0.6827, axis=0)
    if y_type is not None:
        for j in range(r.shape[1]):
            sel = np.asarray(y_type) == j
            if sel.sum() >= 3:
                out[j] = np.quantile(r[sel, j], 0.6827)
    return out


# ---- the diagnosis -------------------------------------------------------------------------


@dataclass(frozen=True)
class Diagnosis:
    """One trial's diagnosis. ``magnitude`` and ``magnitude_sigma`` in ``unit`` (m or rad);
    ``deviation`` the signed estimate of the diagnosed type as (dx m, dy m, dyaw rad), zero
    outside the type; ``estimate`` / ``estimate_sigma`` the joint estimate of all three
    components (dx m, dy m, dyaw rad); ``contributions`` the largest (feature, contribution
    to the diagnosed component's normalised estimate, signed: > 0 supports the diagnosed
    sign); ``note`` why a diagnosis could not read the log (then it is uninformative)."""

    trial: str
    type: str
    probabilities: dict[str, float]
    sign: int
    sign_probability: float
    magnitude: float
    magnitude_sigma: float
    unit: str
    contributions: list[tuple[str, float]]
    estimate: tuple[float, float, float] = (0.0, 0.0, 0.0)
    estimate_sigma: tuple[float, float, float] = (0.0, 0.0, 0.0)
    note: str | None = None

    @property
    def confidence(self) -> float:
        """Probability that type and sign are both right."""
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
                "estimate": dict(zip(COMPONENT_KEYS, self.estimate, strict=True)),
                "estimate_sigma": dict(zip(COMPONENT_KEYS, self.estimate_sigma, strict=True)),
                "contributions": [[n, round(c, 6)] for n, c in self.contributions],
                "note": self.note}


# ---- the model -----------------------------------------------------------------------------


_THREADPOOLS = None


def _single_thread():
    """BLAS/OpenMP limited to one thread: the fits are tiny, and on a busy machine threaded
    BLAS spins (about 10x slower measured on 2 shared cores)."""
    global _THREADPOOLS
    if _THREADPOOLS is None:  # scanning the loaded libraries is slow: once
        from threadpoolctl import ThreadpoolController

        _THREADPOOLS = ThreadpoolController()
    return _THREADPOOLS.limit(limits=1)


_SCALES = np.asarray([TYPE_SCALES[k] for k in DEVIATION_TYPES])


def _targets(labels: Sequence[DeviationLabel]) -> np.ndarray:
    """(n, 3) components normalised by TYPE_SCALES."""
    return np.asarray([[lb.dx_m, lb.dy_m, lb.dyaw_rad] for lb in labels], float) / _SCALES


def _group_splits(groups: np.ndarray, n_splits: int, seed: int) -> list[tuple[np.ndarray,
                                                                               np.ndarray]]:
    from sklearn.model_selection import GroupKFold

    uniq = sorted(set(groups.tolist()))
    k = min(n_splits, len(uniq))
    if k < 2:
        return []
    rng = np.random.default_rng(seed)
    perm = {g: int(i) for g, i in zip(uniq, rng.permutation(len(uniq)), strict=True)}
    coded = np.asarray([perm[g] for g in groups.tolist()])
    return list(GroupKFold(n_splits=k).split(np.zeros(len(groups)), groups=coded))


def _ridge(Z: np.ndarray, Y: np.ndarray, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """Multi-output ridge with intercept: (coef (3, p), intercept (3,))."""
    from sklearn.linear_model import Ridge

    r = Ridge(alpha=alpha).fit(Z, Y)
    return np.atleast_2d(r.coef_), np.atleast_1d(r.intercept_)


def _standardise(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mean = X.mean(axis=0)
    scale = X.std(axis=0)
    scale[scale < 1e-12] = 1.0
    return mean, scale


def _fit_linear(X: np.ndarray, Y: np.ndarray, alpha: float) -> dict:
    mean, scale = _standardise(X)
    coef, icpt = _ridge((X - mean) / scale, Y, alpha)
    return {"mean": mean, "scale": scale, "coef": coef, "intercept": icpt}


def _apply_linear(part: Mapping, X: np.ndarray) -> np.ndarray:
    Z = (np.atleast_2d(X) - np.asarray(part["mean"])) / np.asarray(part["scale"])
    return Z @ np.asarray(part["coef"]).T + np.asarray(part["intercept"])


class DeviationDiagnoser:
    """Joint linear estimate of the approach deviation, read as type / sign / magnitude.

    Hyper-parameters: ``alpha`` (ridge strength; None = chosen from :data:`ALPHA_GRID` by
    grouped cross-validation in the training set), ``signature`` (:class:`SignatureSpec`),
    ``taxonomy`` (append the taxonomy features), ``use_beliefs`` (append the pRCBHT
    beliefs), ``cv_folds`` (grouped folds for alpha, the sigmas and their calibration),
    ``seed`` (fold assignment). Learned state ends in ``_``.
    """

    def __init__(self, alpha: float | None = None, signature: SignatureSpec | None = None,
                 taxonomy: bool = False, use_beliefs: bool = False, cv_folds: int = 5,
                 seed: int = 0):
        self.alpha = alpha
        self.signature = signature if signature is not None else SignatureSpec()
        self.taxonomy = taxonomy
        self.use_beliefs = use_beliefs
        self.cv_folds = cv_folds
        self.seed = seed

    # -- features --------------------------------------------------------------------------
    @property
    def needs_taxonomy(self) -> bool:
        """Whether :func:`prepare_input` must run the taxonomy for this model."""
        return self.taxonomy or self.use_beliefs

    def feature_names(self) -> list[str]:
        names = self.signature.feature_names()
        if self.taxonomy:
            names += _taxonomy_names()
        if self.use_beliefs:
            names += [f"{s}.prcbht_belief" for s in BELIEF_STATES]
        return names

    def features(self, item: DiagnosisInput) -> np.ndarray:
        """The feature vector of one trial, in :meth:`feature_names` order."""
        return self._features(item)[0]

    def _features(self, item: DiagnosisInput) -> tuple[np.ndarray, Signature]:
        sig = wrench_signature(item.time_s, item.wrench, item.approach_start, self.signature)
        parts = [sig.features]
        if self.taxonomy:
            parts.append(_taxonomy_block(item))
        if self.use_beliefs:
            b = item.beliefs or {}
            parts.append(np.asarray([float(b.get(s, 0.0)) for s in BELIEF_STATES]))
        vec = np.concatenate(parts)
        return np.nan_to_num(vec, nan=0.0, posinf=0.0, neginf=0.0), sig

    # -- fitting ---------------------------------------------------------------------------
    def fit(self, X: np.ndarray, labels: Sequence[DeviationLabel],
            groups: Sequence[str] | None = None, names: Sequence[str] | None = None
            ) -> DeviationDiagnoser:
        """Fit on feature rows ``X`` (:meth:`features`) and their labels; every label must
        carry a deviation. ``groups`` (default: the offsets) keep repeats of one deviation in
        one fold of the inner cross-validation."""
        with _single_thread():
            return self._fit(X, labels, groups, names)

    def _oof(self, X: np.ndarray, Y: np.ndarray, splits: list, alpha: float) -> np.ndarray:
        out = np.full(Y.shape, np.nan)
        for train, test in splits:
            out[test] = _apply_linear(_fit_linear(X[train], Y[train], alpha), X[test])
        return out

    def _fit(self, X: np.ndarray, labels: Sequence[DeviationLabel],
             groups: Sequence[str] | None, names: Sequence[str] | None) -> DeviationDiagnoser:
        X = np.asarray(X, float)
        labels = list(labels)
        if X.ndim != 2 or X.shape[0] != len(labels):
            raise DiagnosisError(f"fit: X has shape {X.shape}, {len(labels)} labels")
        if any(lb.is_zero for lb in labels):
            raise DiagnosisError("fit: every training trial needs a non-zero deviation")
        if len(labels) < 4:
            raise DiagnosisError(f"fit: {len(labels)} trials; at least 4 needed")
        self.feature_names_ = list(names) if names is not None else self.feature_names()
        if len(self.feature_names_) != X.shape[1]:
            raise DiagnosisError(f"fit: {len(self.feature_names_)} names for {X.shape[1]} "
                                 "features")
        Y = _targets(labels)
        groups_arr = np.asarray(list(groups) if groups is not None
                                else [lb.group_key() for lb in labels])
        splits = _group_splits(groups_arr, self.cv_folds, self.seed)
        alphas = ALPHA_GRID if self.alpha is None else (float(self.alpha),)
        y_type = np.abs(Y).argmax(axis=1)
        cv_mse: dict[float, float] = {}
        cv_err: dict[float, float] = {}
        oof = {}
        if splits:
            for a in alphas:
                oof[a] = self._oof(X, Y, splits, a)
                cv_mse[a] = float(np.mean((oof[a] - Y) ** 2))
                cv_err[a] = float((np.abs(oof[a]).argmax(axis=1) != y_type).mean())
            # the objective first (type errors), the squared error breaks ties
            alpha = min(alphas, key=lambda a: (cv_err[a], cv_mse[a]))
        else:
            alpha = alphas[0] if self.alpha is not None else 3.0
        model = _fit_linear(X, Y, alpha)
        if splits:
            sigma = np.maximum(robust_sigma(oof[alpha] - Y, y_type), 1e-3)
            temperature = fit_temperature(oof[alpha], y_type)
            oof_acc = float((np.abs(oof[alpha]).argmax(axis=1) == y_type).mean())
        else:  # too few groups to measure: broad guesses (half the generator range)
            sigma, temperature, oof_acc = np.full(3, 0.5), 0.5, None
        self.model_ = {"alpha": float(alpha), "mean": model["mean"].tolist(),
                       "scale": model["scale"].tolist(), "coef": model["coef"].tolist(),
                       "intercept": model["intercept"].tolist(), "sigma": sigma.tolist(),
                       "temperature": float(temperature)}
        self.training_ = {"n_trials": len(labels),
                          "types": {k: int((y_type == i).sum()) for i, k in
                                    enumerate(DEVIATION_TYPES)},
                          "cv_folds": len(splits),
                          "cv_mse_per_alpha": {f"{a:g}": v for a, v in cv_mse.items()},
                          "cv_type_error_per_alpha": {f"{a:g}": v for a, v in cv_err.items()},
                          "oof_type_accuracy": oof_acc}
        return self

    # -- prediction ------------------------------------------------------------------------
    def _check(self) -> None:
        if not hasattr(self, "model_"):
            raise DiagnosisError("the diagnoser is not fitted")

    def _width(self, X: np.ndarray, name: str = "") -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, float))
        n = len(self.model_["mean"])
        if X.shape[1] != n:
            raise DiagnosisError(f"{name or 'trial'}: {X.shape[1]} features, the model "
                                 f"expects {n}")
        return X

    def predict_components(self, X: np.ndarray) -> np.ndarray:
        """(n, 3) estimated (dx m, dy m, dyaw rad)."""
        self._check()
        return _apply_linear(self.model_, self._width(X)) * _SCALES

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        """(n, 3) calibrated probabilities of x, y, yaw."""
        self._check()
        mu = _apply_linear(self.model_, self._width(X))
        return type_probabilities(mu, self.model_["temperature"])

    def predict(self, X: np.ndarray) -> list[str]:
        return [DEVIATION_TYPES[i] for i in self.predict_proba(X).argmax(axis=1)]

    def diagnose_vector(self, x: np.ndarray, name: str = "", n_contributions: int = 5
                        ) -> Diagnosis:
        self._check()
        m = self.model_
        x = self._width(np.asarray(x, float).ravel()[None], name)[0]
        mu = _apply_linear(m, x[None])[0]
        p_type = type_probabilities(mu[None], m["temperature"])[0]
        ti = int(np.abs(mu).argmax())
        kind = DEVIATION_TYPES[ti]
        sign = 1 if mu[ti] >= 0 else -1
        p_sign = sign_probability(mu[ti], m["sigma"][ti])
        sigma = np.asarray(m["sigma"]) * _SCALES
        z = (x - np.asarray(m["mean"])) / np.asarray(m["scale"])
        contrib = sign * np.asarray(m["coef"][ti]) * z
        order = np.argsort(-np.abs(contrib))[:n_contributions]
        est = mu * _SCALES
        return Diagnosis(trial=name, type=kind,
                         probabilities={k: float(v) for k, v in zip(DEVIATION_TYPES, p_type,
                                                                     strict=True)},
                         sign=sign, sign_probability=p_sign,
                         magnitude=float(abs(est[ti])),
                         magnitude_sigma=float(sigma[ti]), unit=TYPE_UNITS[kind],
                         contributions=[(self.feature_names_[i], float(contrib[i]))
                                        for i in order],
                         estimate=tuple(float(v) for v in est),
                         estimate_sigma=tuple(float(v) for v in sigma))

    def diagnose(self, item: DiagnosisInput) -> Diagnosis:
        """Diagnose one prepared trial. A log that ends before the signature's baseline is
        complete gives an uninformative diagnosis (uniform type, sign probability ½, a
        ``note``), so its confidence is low and no retry is made on it."""
        self._check()
        vec, sig = self._features(item)
        if not sig.readable:
            t0 = self.signature.start_s
            sigma = tuple(float(v) for v in np.asarray(self.model_["sigma"]) * _SCALES)
            return Diagnosis(trial=item.name, type=DEVIATION_TYPES[0],
                             probabilities={k: 1.0 / 3.0 for k in DEVIATION_TYPES}, sign=1,
                             sign_probability=0.5, magnitude=0.0, magnitude_sigma=sigma[0],
                             unit=TYPE_UNITS[DEVIATION_TYPES[0]], contributions=[],
                             estimate=(0.0, 0.0, 0.0), estimate_sigma=sigma,
                             note=f"the log ends before the wrench signature ({t0:g} s after "
                                  "the Approach starts): nothing to diagnose")
        return self.diagnose_vector(vec, item.name)

    def diagnose_trial(self, trial: Any, prcbht: Any | None = None,
                       approach_start_s: float | None = None) -> Diagnosis:
        """Read and diagnose one trial folder (or :class:`rcbht.trial.Trial`); runs the
        taxonomy only if the model needs it (``prcbht`` only for ``use_beliefs`` models)."""
        item = prepare_input(trial, prcbht if self.use_beliefs else None,
                             taxonomy=self.needs_taxonomy, approach_start_s=approach_start_s)
        return self.diagnose(item)

    # -- persistence -----------------------------------------------------------------------
    def get_params(self) -> dict:
        return {"alpha": self.alpha, "signature": asdict(self.signature),
                "taxonomy": self.taxonomy, "use_beliefs": self.use_beliefs,
                "cv_folds": self.cv_folds, "seed": self.seed}

    def to_json(self) -> dict:
        self._check()
        return {"format": FORMAT_NAME, "format_version": FORMAT_VERSION,
                "params": self.get_params(), "types": list(DEVIATION_TYPES),
                "type_scales": dict(TYPE_SCALES), "feature_names": self.feature_names_,
                "model": self.model_, "training": self.training_}

    def save(self, path: str | os.PathLike) -> Path:
        """Write plain JSON (temporary file, then rename)."""
        return write_json_atomic(path, self.to_json())

    @classmethod
    def from_json(cls, data: Mapping, source: str = "model") -> DeviationDiagnoser:
        if not isinstance(data, Mapping) or data.get("format") != FORMAT_NAME:
            raise DiagnosisError(f"{source}: not a {FORMAT_NAME} model file")
        if data.get("format_version") != FORMAT_VERSION:
            raise DiagnosisError(f"{source}: format_version {data.get('format_version')!r} "
                                 f"(this code reads {FORMAT_VERSION}; refit it with rcbht "
                                 "diagnose-train)")
        try:
            params = dict(data["params"])
            params["signature"] = SignatureSpec(**params["signature"])
            obj = cls(**params)
            obj.model_ = dict(data["model"])
            obj.feature_names_ = list(data["feature_names"])
            obj.training_ = dict(data.get("training") or {})
            n = len(obj.model_["mean"])
            if (len(obj.feature_names_) != n or len(obj.model_["coef"]) != 3
                    or any(len(row) != n for row in obj.model_["coef"])
                    or len(obj.model_["sigma"]) != 3):
                raise ValueError("feature count mismatch")
            float(obj.model_["temperature"])
        except (KeyError, TypeError, ValueError, IndexError, DiagnosisError) as exc:
            raise DiagnosisError(f"{source}: malformed diagnoser model ({exc})") from None
        return obj

    @classmethod
    def load(cls, path: str | os.PathLike) -> DeviationDiagnoser:
        path = Path(path)
        try:
            data = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise DiagnosisError(f"{path}: cannot read model JSON ({exc})") from None
        return cls.from_json(data, str(path))


# ---- evaluation ----------------------------------------------------------------------------


def cross_validate(X: np.ndarray, labels: Sequence[DeviationLabel], groups: Sequence[str],
                   n_splits: int = 5, seed: int = 0, names: Sequence[str] | None = None,
                   **params: Any) -> dict:
    """Grouped k-fold evaluation (no deviation in both a training and a test fold; each
    training fold runs its own inner grouped CV for alpha and the sigmas: nested).

    Returns the held-out figures for ``all`` trials, the ``single``-component ones and the
    ``multi``-component ones:
    ``type_accuracy`` (dominant type), ``sign_accuracy`` (sign of the true dominant component,
    over trials whose type was right), ``median_abs_error`` per type (m or rad, type right),
    ``coverage_1sigma`` (share of those |errors| <= sigma), ``per_type`` recall,
    ``confusion`` (rows true x/y/yaw, columns diagnosed), and per component over every trial
    where it is non-zero: ``component_sign_accuracy`` and ``component_median_abs_error``;
    plus the per-trial ``rows``.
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
    rows = _rows(labels, preds, groups_arr.tolist())
    return {"folds": len(splits), **_parts(rows), "rows": rows}


def evaluate(model: DeviationDiagnoser, X: np.ndarray, labels: Sequence[DeviationLabel]
             ) -> dict:
    """The figures of :func:`cross_validate` for a fitted model on held-out trials."""
    X = np.atleast_2d(np.asarray(X, float))
    labels = list(labels)
    if X.shape[0] != len(labels):
        raise DiagnosisError(f"evaluate: {X.shape[0]} feature rows, {len(labels)} labels")
    preds = [model.diagnose_vector(x, str(i)) for i, x in enumerate(X)]
    rows = _rows(labels, preds, [lb.group_key() for lb in labels])
    return {**_parts(rows), "rows": rows}


def _parts(rows: list[dict]) -> dict:
    return {"all": _figures(rows), "single": _figures([r for r in rows if r["single"]]),
            "multi": _figures([r for r in rows if not r["single"]])}


def _rows(labels: Sequence[DeviationLabel], preds: Sequence[Diagnosis | None],
          groups: Sequence[str]) -> list[dict]:
    rows = []
    for lb, d, g in zip(labels, preds, groups, strict=True):
        assert d is not None
        true_kind = lb.dominant_type
        rows.append({"group": g, "true": [lb.dx_m, lb.dy_m, lb.dyaw_rad],
                     "estimate": list(d.estimate), "true_type": true_kind, "type": d.type,
                     "type_ok": d.type == true_kind, "single": lb.n_components == 1,
                     "true_sign": lb.sign, "sign": d.sign, "sign_ok": d.sign == lb.sign,
                     "true_magnitude": lb.magnitude, "magnitude": d.magnitude,
                     "sigma": d.magnitude_sigma, "confidence": d.confidence,
                     "probability": d.probabilities})
    return rows


def _figures(sub: list[dict]) -> dict:
    ok = [r for r in sub if r["type_ok"]]
    err = {k: [abs(r["magnitude"] - r["true_magnitude"]) for r in ok if r["type"] == k]
           for k in DEVIATION_TYPES}
    comp_sign, comp_err = {}, {}
    for j, k in enumerate(DEVIATION_TYPES):
        have = [r for r in sub if r["true"][j] != 0.0]
        comp_sign[k] = (float(np.mean([np.sign(r["estimate"][j]) == np.sign(r["true"][j])
                                       for r in have])) if have else None)
        comp_err[k] = (float(np.median([abs(r["estimate"][j] - r["true"][j]) for r in have]))
                       if have else None)
    confusion = [[sum(1 for r in sub if r["true_type"] == a and r["type"] == b)
                  for b in DEVIATION_TYPES] for a in DEVIATION_TYPES]
    return {
        "n": len(sub),
        "type_accuracy": float(np.mean([r["type_ok"] for r in sub])) if sub else None,
        "sign_accuracy": float(np.mean([r["sign_ok"] for r in ok])) if ok else None,
        "median_abs_error": {k: float(np.median(v)) if v else None for k, v in err.items()},
        "coverage_1sigma": float(np.mean([abs(r["magnitude"] - r["true_magnitude"])
                                          <= r["sigma"] for r in ok])) if ok else None,
        "per_type": {k: {"n": sum(r["true_type"] == k for r in sub),
                         "recall": float(np.mean([r["type_ok"] for r in sub
                                                  if r["true_type"] == k]))
                         if any(r["true_type"] == k for r in sub) else None}
                     for k in DEVIATION_TYPES},
        "confusion": confusion,
        "component_sign_accuracy": comp_sign,
        "component_median_abs_error": comp_err,
    }


__all__ = [
    "ALPHA_GRID", "DEVIATION_TYPES", "FORMAT_NAME", "FORMAT_VERSION", "TYPE_SCALES",
    "DeviationDiagnoser", "DeviationLabel", "Diagnosis", "DiagnosisError", "DiagnosisInput",
    "Signature", "SignatureSpec", "cross_validate", "evaluate", "fit_temperature", "robust_sigma",
    "sign_probability", "type_probabilities",
    "label_from_trial_json", "parse_deviation_name", "prepare_input", "read_labels_csv",
    "wrench_signature",
]
