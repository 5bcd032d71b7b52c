"""The probabilistic RCBHT as a model object (scikit-learn conventions, plain-JSON persistence).

>>> model = PRCBHT(profile="rcbht-2016").fit(training_trials)      # doctest: +SKIP
>>> model.predict(trial)                                            # doctest: +SKIP
{"trial": ..., "verdict": "success"|"failure", "failed_state": None|"Rotation"|"Snap"|"Mating",
 "beliefs": {"Rotation": {"belief", "threshold", "passed", "status"}, ..., "svl_level": ...}}

A trial is an :class:`rcbht.state_llbs.LLBTrial` (per-axis final LLB matrices + state times),
an :class:`rcbht.trial.Trial` (its LLBs come from :func:`rcbht.taxonomy.analyze`) or a trial
folder path. Pipeline per trial: per-state LLB lists and cumulative durations
(:mod:`rcbht.state_llbs`) -> Bayes filter per state and axis (:mod:`rcbht.llb_filter`) -> key-LLB
products and HLB belief curves (:mod:`rcbht.hlb_belief`) -> SVL verdict (:mod:`rcbht.svl`).

``fit`` learns the tables of spec §7.2 from the successful training trials (or takes the shipped
tables of Appendix D) and the SVL thresholds; with ``profile="cv"`` it first chooses filter
variant, key table, window, statistic, alignment and table source by k-fold cross-validation
inside the training data (balanced accuracy; needs labelled failures among the training trials).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from rcbht import llb_filter
from rcbht.hlb_belief import KEY_TABLES, Curve, hlb_curves, key_product
from rcbht.prcbht_settings import CV_GRID, DEFAULT_PROFILE, PRCBHTSettings, get_settings
from rcbht.state_llbs import STATES, LLBTrial, StateObservations, observe, read_octave_llbs
from rcbht.svl import SVLError, Verdict, fit_thresholds, verdict
from rcbht.training import StateTables, TrainingError, shipped_tables, train_tables
from rcbht.writers import write_json_atomic

FORMAT = "snapsense-prcbht"
FORMAT_VERSION = 1
LLB_SOURCES = ("taxonomy", "octave")
BUNDLED_MODEL = "models/prcbht_default.json"
"""Package-relative path of the bundled model (``rcbht train ... --out`` rebuilds it)."""


class ModelError(ValueError):
    """A model file or a call the model cannot serve (one line, names the file or parameter)."""


# ---------------------------------------------------------------------------------------------
# Inputs

def to_llb_trial(item: Any, taxonomy_profile: str = DEFAULT_PROFILE,
                 llb_source: str = "taxonomy") -> LLBTrial:
    """An :class:`LLBTrial` from an LLBTrial, a :class:`rcbht.trial.Trial` or a trial folder.

    ``llb_source="octave"`` reads a folder's Octave-oracle LLB dump instead of running the
    taxonomy (authors' data only; for cross-checks and fast development).
    """
    if isinstance(item, LLBTrial):
        return item
    if llb_source not in LLB_SOURCES:
        raise ValueError(f"llb_source must be one of {LLB_SOURCES}, got {llb_source!r}")
    if isinstance(item, str | os.PathLike):
        if llb_source == "octave":
            return read_octave_llbs(item)
        from rcbht.trial import read_trial

        item = read_trial(item)
    from rcbht.trial import Trial

    if not isinstance(item, Trial):
        raise TypeError(f"cannot use a {type(item).__name__} as a trial")
    from rcbht.profiles import get_profile
    from rcbht.taxonomy import analyze

    tax = analyze(item, get_profile(taxonomy_profile))
    llbs = {axis: np.asarray(tax.axes[axis].llbs, float) for axis in tax.axes}
    h = hashlib.sha256(item.name.encode())
    h.update(np.ascontiguousarray(item.wrench).tobytes())
    h.update(np.asarray(item.state_times_s, float).tobytes())
    return LLBTrial(item.name, llbs, tuple(item.state_times_s), item.t_end_s, item.period_s,
                    h.hexdigest())


def manifest_hash(trials: Sequence[LLBTrial], labels: Sequence[bool] | None = None) -> str:
    """sha256 over the sorted (name, content digest, label) lines of the training set."""
    labels = labels if labels is not None else [True] * len(trials)
    lines = sorted(f"{t.name}\t{t.content_digest()}\t{'success' if y else 'failure'}"
                   for t, y in zip(trials, labels, strict=True))
    return hashlib.sha256("\n".join(lines).encode()).hexdigest()


# ---------------------------------------------------------------------------------------------
# The per-trial pipeline as pure functions

def sticky_durations(obs: StateObservations) -> np.ndarray:
    """The code's measurement vector x (spec §7.1): per hypothesis the cumulative duration at
    the last sample where it was the current LLB, 0 before; (K, axes, 6)."""
    k = len(obs.t_s)
    mask = obs.current[..., None] == np.arange(6)
    idx = np.where(mask, np.arange(k)[:, None, None], -1)
    idx = np.maximum.accumulate(idx, axis=0)
    x = np.take_along_axis(obs.cumulative_s, np.maximum(idx, 0), axis=0)
    return np.where(idx >= 0, x, 0.0)


def filter_state(obs: StateObservations, tables: StateTables, settings: PRCBHTSettings
                 ) -> tuple[np.ndarray, np.ndarray]:
    """LLB beliefs of one state: (K, 6 axes, 6 LLBs) and valid (K, 6 axes)."""
    if len(obs.t_s) == 0:
        return np.zeros((0, 6, 6)), np.zeros((0, 6), bool)
    if settings.filter == "code":
        return llb_filter.run_code(tables.transition, tables.prior, tables.mean_s,
                                   tables.variance_s2, sticky_durations(obs))
    observed = obs.current >= 0
    z = np.take_along_axis(obs.cumulative_s, np.maximum(obs.current, 0)[..., None], axis=2)
    return llb_filter.run_paper(tables.transition, tables.prior, tables.mean_s,
                                tables.variance_s2, z[..., 0], observed, settings.var_floor_s2)


@dataclass(frozen=True)
class BeliefTrace:
    """Everything the pipeline computed for one trial (for plots and debugging)."""

    trial: str
    observations: dict[str, StateObservations]
    llb_beliefs: dict[str, tuple[np.ndarray, np.ndarray]]
    key_products: dict[str, Curve]
    hlb: dict[str, Curve]


def trace_trial(trial: LLBTrial, tables: Mapping[str, StateTables], settings: PRCBHTSettings,
                observations: dict[str, StateObservations] | None = None) -> BeliefTrace:
    obs = observations if observations is not None else observe(trial, settings.mating_cap_s)
    bel = {s: filter_state(obs[s], tables[s], settings) for s in STATES}
    return _curves_from_beliefs(trial.name, obs, bel, settings)


def _curves_from_beliefs(name: str, obs: dict[str, StateObservations],
                         bel: dict[str, tuple[np.ndarray, np.ndarray]],
                         settings: PRCBHTSettings) -> BeliefTrace:
    keys = KEY_TABLES[settings.key_table]
    kp = {s: (key_product(bel[s][0], bel[s][1], keys[s], settings.ct_running_max)
              if len(bel[s][0]) else Curve.empty()) for s in STATES}
    return BeliefTrace(name, obs, bel, kp, hlb_curves(kp, settings.window, settings.hlb_method))


def _verdict_json(name: str, v: Verdict) -> dict:
    return {"trial": name, "verdict": "success" if v.success else "failure",
            "failed_state": v.failed_state, "beliefs": v.beliefs_json()}


# ---------------------------------------------------------------------------------------------
# The estimator

class PRCBHT:
    """Probabilistic RCBHT verifier.

    Parameters are hyper-parameters only: ``profile`` names a :mod:`rcbht.prcbht_settings`
    profile; every keyword overrides one field of it (``filter``, ``key_table``, ``window``,
    ``statistic``, ``align``, ``mating_cap_s``, ``tables``, ``var_floor_s2``, ...).
    ``llb_source`` says where the LLBs of trial folders come from (``taxonomy`` or ``octave``).
    ``cv_folds`` is the number of folds of the ``cv`` profile.

    Learned state: ``settings_``, ``tables_``, ``thresholds_``, ``training_`` (trial names,
    manifest hash), ``cv_results_`` (``cv`` profile only).
    """

    def __init__(self, profile: str = DEFAULT_PROFILE, *, llb_source: str = "taxonomy",
                 cv_folds: int = 5, **overrides: Any) -> None:
        self.profile = profile
        self.llb_source = llb_source
        self.cv_folds = cv_folds
        self.overrides = overrides
        self._settings()  # validate early

    def _settings(self) -> PRCBHTSettings:
        base = get_settings(self.profile)
        kw = dict(self.overrides)
        if kw.get("key_table") is not None and "ct_running_max" not in kw:
            kw["ct_running_max"] = kw["key_table"] == "code"  # the CT rule goes with its table
        try:
            return base.with_overrides(**kw)
        except TypeError as exc:
            raise ValueError(f"unknown pRCBHT setting: {exc}") from None

    # -- fitting ---------------------------------------------------------------------------
    def _inputs(self, trials: Sequence[Any]) -> list[LLBTrial]:
        s = self._settings()
        return [to_llb_trial(t, s.taxonomy_profile, self.llb_source) for t in trials]

    def fit(self, trials: Sequence[Any], y: Sequence[Any] | None = None) -> PRCBHT:
        """Learn tables and thresholds from the successful trials among ``trials``.

        ``y``: per trial ``"success"``/``"failure"`` (or bool); None = all successes. Failures are
        used only by the ``cv`` profile to choose its setting.
        """
        llb_trials = self._inputs(trials)
        labels = [True] * len(llb_trials) if y is None else [_as_success(v) for v in y]
        if len(labels) != len(llb_trials):
            raise ValueError(f"fit: {len(llb_trials)} trials but {len(labels)} labels")
        settings = self._settings()
        self.cv_results_ = None
        if self.profile == "cv":
            settings, self.cv_results_ = cross_validate(llb_trials, labels, settings,
                                                        self.cv_folds)
        successes = [t for t, ok in zip(llb_trials, labels, strict=True) if ok]
        if not successes:
            raise TrainingError("fit: no successful training trial")
        self.settings_ = settings
        self.tables_ = _tables_for(successes, settings)
        self.thresholds_ = _thresholds_for(successes, self.tables_, settings)
        self.training_ = {"n_trials": len(llb_trials), "n_successes": len(successes),
                          "trials": sorted(t.name for t in llb_trials),
                          "manifest_sha256": manifest_hash(llb_trials, labels)}
        return self

    @classmethod
    def from_shipped_tables(cls, thresholds: Mapping[str, float], profile: str = "shipped-2012",
                            **overrides: Any) -> PRCBHT:
        """A model from the original's shipped tables (Appendix D) and given thresholds
        (e.g. :data:`rcbht.svl.PAPER_THRESHOLDS`), without training trials."""
        model = cls(profile, **{**overrides, "tables": "shipped"})
        s = model._settings()
        model.settings_ = s
        model.tables_ = shipped_tables(s.shipped_variant)
        model.thresholds_ = {st: float(thresholds[st]) for st in STATES}
        model.training_ = {"n_trials": 0, "n_successes": 0, "trials": [],
                           "manifest_sha256": hashlib.sha256(b"").hexdigest(),
                           "thresholds_source": "given"}
        model.cv_results_ = None
        return model

    # -- prediction ------------------------------------------------------------------------
    def _check_fitted(self) -> None:
        if not hasattr(self, "thresholds_"):
            raise ModelError("this PRCBHT is not fitted yet: call fit() or load()")

    def trace(self, trial: Any) -> BeliefTrace:
        """All per-sample LLB and HLB beliefs of one trial."""
        self._check_fitted()
        t = to_llb_trial(trial, self.settings_.taxonomy_profile, self.llb_source)
        return trace_trial(t, self.tables_, self.settings_)

    def _verdict(self, trace: BeliefTrace) -> Verdict:
        s = self.settings_
        return verdict(trace.hlb, self.thresholds_, s.window, s.statistic, s.comparison)

    def judge(self, trace: BeliefTrace) -> dict:
        """Verdict dict of an already computed :meth:`trace` (no recomputation)."""
        self._check_fitted()
        return _verdict_json(trace.trial, self._verdict(trace))

    def predict(self, trial: Any) -> dict:
        """Verdict dict of one trial (see the module docstring)."""
        return self.judge(self.trace(trial))

    def predict_proba(self, trial: Any) -> dict[str, float]:
        """Per-state success belief: stat of B(k) over the state's transitional window
        (0 for an unreached or degenerate state)."""
        v = self._verdict(self.trace(trial))
        return {s: v.states[s].belief for s in STATES}

    # -- persistence -----------------------------------------------------------------------
    def to_json(self) -> dict:
        self._check_fitted()
        return {"format": FORMAT, "format_version": FORMAT_VERSION, "profile": self.profile,
                "llb_source": self.llb_source, "cv_folds": self.cv_folds,
                "settings": self.settings_.to_json(),
                "thresholds": dict(self.thresholds_),
                "tables": {s: self.tables_[s].to_json() for s in STATES},
                "training": self.training_, "cv_results": self.cv_results_}

    def save(self, path: str | os.PathLike) -> Path:
        """Write the model as plain JSON (temporary file, then rename)."""
        return write_json_atomic(path, self.to_json())

    @classmethod
    def load(cls, path: str | os.PathLike) -> PRCBHT:
        path = Path(path)
        try:
            d = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise ModelError(f"{path}: cannot read model JSON ({exc})") from None
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise ModelError(f"{path}: not a {FORMAT} model file")
        if d.get("format_version") != FORMAT_VERSION:
            raise ModelError(f"{path}: format_version {d.get('format_version')!r} "
                             f"(this code reads {FORMAT_VERSION})")
        try:
            settings = PRCBHTSettings.from_json(d["settings"])
            model = cls(d["profile"], llb_source=d.get("llb_source", "taxonomy"),
                        cv_folds=d.get("cv_folds", 5))
            model.settings_ = settings
            model.tables_ = {s: StateTables.from_json(d["tables"][s]) for s in STATES}
            model.thresholds_ = {s: float(d["thresholds"][s]) for s in STATES}
            model.training_ = d["training"]
            model.cv_results_ = d.get("cv_results")
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelError(f"{path}: malformed model ({exc})") from None
        return model


def _as_success(v: Any) -> bool:
    if isinstance(v, bool | np.bool_):
        return bool(v)
    if v in ("success", "failure"):
        return v == "success"
    raise ValueError(f"label must be 'success', 'failure' or bool, got {v!r}")


def _tables_for(successes: Sequence[LLBTrial], settings: PRCBHTSettings
                ) -> dict[str, StateTables]:
    if settings.tables == "shipped":
        return shipped_tables(settings.shipped_variant)
    return train_tables(successes, settings.training, settings.mating_cap_s)


def _thresholds_for(successes: Sequence[LLBTrial], tables: Mapping[str, StateTables],
                    settings: PRCBHTSettings) -> dict[str, float]:
    curves = [trace_trial(t, tables, settings).hlb for t in successes]
    return fit_thresholds(curves, settings.window, settings.statistic, settings.align)


# ---------------------------------------------------------------------------------------------
# Cross-validated setting (profile "cv")

def _grid(base: PRCBHTSettings) -> list[PRCBHTSettings]:
    out = []
    names = list(CV_GRID) + ["tables"]
    for values in itertools.product(*CV_GRID.values(), ("train", "shipped")):
        kw = dict(zip(names, values, strict=True))
        kw["ct_running_max"] = kw["key_table"] == "code"
        out.append(replace(base, **kw))
    return out


def _balanced_accuracy(y_true: Sequence[bool], y_pred: Sequence[bool]) -> float:
    yt, yp = np.asarray(y_true, bool), np.asarray(y_pred, bool)
    rates = [float((yp[yt == c] == c).mean()) for c in (True, False) if (yt == c).any()]
    return float(np.mean(rates)) if rates else 0.0


def cross_validate(trials: Sequence[LLBTrial], labels: Sequence[bool], base: PRCBHTSettings,
                   folds: int) -> tuple[PRCBHTSettings, dict]:
    """Choose the setting with the best k-fold balanced accuracy inside the training data.

    Successes and failures are split into ``folds`` folds each (deterministically, by sorted
    trial name); each fold's held-out trials are judged by a model fitted on the other folds'
    successes. Ties keep the earlier setting of the grid.
    """
    succ = sorted((t for t, y in zip(trials, labels, strict=True) if y), key=lambda t: t.name)
    fail = sorted((t for t, y in zip(trials, labels, strict=True) if not y), key=lambda t: t.name)
    if len(succ) < 2 or not fail:
        raise TrainingError("profile 'cv' needs >= 2 successful and >= 1 failed labelled "
                            f"training trials (got {len(succ)} and {len(fail)})")
    k = max(2, min(folds, len(succ)))
    fold_of = {t.name: i % k for i, t in enumerate(succ)}
    fold_of.update({t.name: i % k for i, t in enumerate(fail)})
    everyone = succ + fail
    obs = {t.name: observe(t, base.mating_cap_s) for t in everyone}
    grid = _grid(base)
    y_true = [True] * len(succ) + [False] * len(fail)
    preds: dict[int, list[bool]] = {i: [True] * len(everyone) for i in range(len(grid))}
    for f in range(k):
        train = [t for t in succ if fold_of[t.name] != f]
        held = [i for i, t in enumerate(everyone) if fold_of[t.name] == f]
        needed = {t.name for t in train} | {everyone[i].name for i in held}
        cache: dict[tuple, dict] = {}
        for gi, s in enumerate(grid):
            tkey = (s.tables, s.filter)
            if tkey not in cache:
                try:
                    tables = _tables_for(train, s)
                except TrainingError:
                    tables = None
                bel = {} if tables is None else {
                    t.name: {st: filter_state(obs[t.name][st], tables[st], s) for st in STATES}
                    for t in everyone if t.name in needed}
                cache[tkey] = bel
            bel = cache[tkey]
            if not bel:
                for i in held:
                    preds[gi][i] = False
                continue
            curves = {n: _curves_from_beliefs(n, obs[n], b, s).hlb for n, b in bel.items()}
            try:
                theta = fit_thresholds([curves[t.name] for t in train], s.window, s.statistic,
                                       s.align)
            except SVLError:
                for i in held:
                    preds[gi][i] = False
                continue
            for i in held:
                v = verdict(curves[everyone[i].name], theta, s.window, s.statistic, s.comparison)
                preds[gi][i] = v.success
    scores = [_balanced_accuracy(y_true, preds[i]) for i in range(len(grid))]
    best = int(np.argmax(scores))
    chosen = grid[best]
    results = {"folds": k, "n_successes": len(succ), "n_failures": len(fail),
               "criterion": "balanced accuracy of held-out training trials",
               "best_score": scores[best],
               "chosen": {n: getattr(chosen, n) for n in (*CV_GRID, "tables")},
               "scores": [{**{n: getattr(g, n) for n in (*CV_GRID, "tables")}, "score": sc}
                          for g, sc in zip(grid, scores, strict=True)]}
    return chosen, results


# ---------------------------------------------------------------------------------------------
# The bundled model

def bundled_model_path() -> Path:
    """``rcbht/models/prcbht_default.json`` inside the installed package."""
    from importlib import resources

    return Path(str(resources.files("rcbht").joinpath(BUNDLED_MODEL)))


def load_bundled() -> PRCBHT:
    """The bundled pRCBHT model; without the file, the shipped tables (Appendix D) with the
    paper's thresholds (~0.27 / 0.51 / 0.74)."""
    path = bundled_model_path()
    if path.is_file():
        return PRCBHT.load(path)
    from rcbht.svl import PAPER_THRESHOLDS

    return PRCBHT.from_shipped_tables(PAPER_THRESHOLDS)
