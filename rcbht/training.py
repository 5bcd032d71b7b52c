"""Training tables of the pRCBHT filter (spec §7.2 [RECONSTRUCTION], Appendix D).

For K successful training trials, per automaton state s, axis a and LLB l (per-state lists of
spec §7.1, :mod:`rcbht.state_llbs`):

* cumulative duration ``d_k(s,a,l)`` = sum of (end - start) of l's entries; state duration T_k(s)
* measurement mean ``mu = mean_k d_k`` [s] and variance ``var = mean_k (d_k - mu)^2``
  (``var_ddof`` 0 as in the shipped tables) [s^2]
* prior ``pi = mu / mean_k T_k`` (``ratio_of_means``) or ``mean_k d_k / T_k``
  (``mean_of_ratios``)
* transitions: ``C(i, j)`` = changes from LLB j to LLB i between consecutive list entries summed
  over trials, ``self_count`` on the diagonal (default: K, as in the shipped tables), then
  ``T = C / sum(C)`` (``grand_total``, shipped) or each LLB's outgoing counts normalised to 1
  (``per_row``, the paper's "fraction of counts per LLB"; column-stochastic in our i = next,
  j = previous layout, so the prediction is a proper Markov step).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources

import numpy as np

from rcbht.state_llbs import AXES, PROB_LLBS, STATES, LLBTrial, observe

PRIOR_MODES = ("ratio_of_means", "mean_of_ratios")
TRANSITION_NORMS = ("grand_total", "per_row")
SHIPPED_TABLES = "shipped_tables_20120525.json"


class TrainingError(ValueError):
    """Training data that cannot give a model (no trial reaches a state, ...)."""


@dataclass(frozen=True)
class StateTables:
    """Learned numbers of one automaton state, rows = axes Fx..Mz, columns = FX CT PS PL SH AL."""

    prior: np.ndarray
    """(6 axes, 6 LLBs) fraction of the state's duration."""
    mean_s: np.ndarray
    """(6, 6) mean cumulative duration [s]."""
    variance_s2: np.ndarray
    """(6, 6) variance of the cumulative duration [s^2]."""
    transition: np.ndarray
    """(6 axes, 6, 6) T[a, i, j]: i = LLB at t, j = LLB at t-1."""
    transition_counts: np.ndarray | None = None
    """(6, 6, 6) integer counts C (None when unknown)."""

    def to_json(self) -> dict:
        d = {"prior": self.prior.tolist(), "mean_s": self.mean_s.tolist(),
             "variance_s2": self.variance_s2.tolist(), "transition": self.transition.tolist()}
        if self.transition_counts is not None:
            d["transition_counts"] = self.transition_counts.astype(int).tolist()
        return d

    @classmethod
    def from_json(cls, d: dict) -> StateTables:
        counts = d.get("transition_counts")
        tables = cls(np.array(d["prior"], float), np.array(d["mean_s"], float),
                     np.array(d["variance_s2"], float), np.array(d["transition"], float),
                     None if counts is None else np.array(counts, float))
        tables.validate()
        return tables

    def validate(self) -> None:
        for name, arr, shape in (("prior", self.prior, (6, 6)), ("mean_s", self.mean_s, (6, 6)),
                                 ("variance_s2", self.variance_s2, (6, 6)),
                                 ("transition", self.transition, (6, 6, 6))):
            if arr.shape != shape:
                raise TrainingError(f"table {name}: shape {arr.shape}, expected {shape}")
            if not np.all(np.isfinite(arr)) or np.any(arr < 0):
                raise TrainingError(f"table {name}: values must be finite and >= 0")
        if np.any(np.einsum("aii->ai", self.transition) <= 0):
            raise TrainingError("transition tables need a positive diagonal (self_count >= 1)")


@dataclass(frozen=True)
class TrainingParams:
    """The free choices of spec §7.2."""

    var_ddof: int = 0
    prior_mode: str = "ratio_of_means"
    self_count: int | None = None
    """Diagonal count per axis; None = the number of training trials (shipped tables: 7)."""
    transition_norm: str = "grand_total"

    def __post_init__(self) -> None:
        if self.prior_mode not in PRIOR_MODES:
            raise ValueError(f"prior_mode must be one of {PRIOR_MODES}, got {self.prior_mode!r}")
        if self.transition_norm not in TRANSITION_NORMS:
            raise ValueError(f"transition_norm must be one of {TRANSITION_NORMS}, "
                             f"got {self.transition_norm!r}")
        if self.var_ddof not in (0, 1):
            raise ValueError(f"var_ddof must be 0 or 1, got {self.var_ddof}")
        if self.self_count is not None and self.self_count < 1:
            raise ValueError(f"self_count must be >= 1, got {self.self_count}")


def normalize_transitions(counts: np.ndarray, norm: str) -> np.ndarray:
    """(A, 6, 6) counts to transition tables (see module docstring)."""
    counts = np.asarray(counts, float)
    if norm == "grand_total":
        total = counts.sum(axis=(-2, -1), keepdims=True)
        return counts / np.where(total > 0, total, 1.0)
    col = counts.sum(axis=-2, keepdims=True)  # outgoing counts of each previous LLB j
    return counts / np.where(col > 0, col, 1.0)


def llb_sequence_counts(entries: np.ndarray) -> np.ndarray:
    """(6, 6) changes j -> i between consecutive usable entries of one state list."""
    codes = entries[:, 0].astype(int) if len(entries) else np.zeros(0, int)
    codes = codes[codes >= 0]
    c = np.zeros((6, 6))
    if len(codes) > 1:
        prev, nxt = codes[:-1], codes[1:]
        change = prev != nxt
        np.add.at(c, (nxt[change], prev[change]), 1.0)
    return c


def durations(entries: np.ndarray) -> np.ndarray:
    """(6,) cumulative duration [s] of each LLB in one state list."""
    d = np.zeros(6)
    if len(entries):
        codes = entries[:, 0].astype(int)
        ok = codes >= 0
        np.add.at(d, codes[ok], entries[ok, 2] - entries[ok, 1])
    return d


def train_tables(trials: Sequence[LLBTrial], params: TrainingParams = TrainingParams(),
                 mating_cap_s: float | None = None) -> dict[str, StateTables]:
    """Tables per state from successful training trials (spec §7.2)."""
    if not trials:
        raise TrainingError("no training trials")
    per_state: dict[str, list[tuple[np.ndarray, float, np.ndarray]]] = {s: [] for s in STATES}
    for trial in trials:
        obs = observe(trial, mating_cap_s)
        for s in STATES:
            w = obs[s].window
            if not (w.reached and w.complete):
                continue
            d = np.stack([durations(e) for e in obs[s].lists])          # (A, 6)
            c = np.stack([llb_sequence_counts(e) for e in obs[s].lists])  # (A, 6, 6)
            per_state[s].append((d, w.end_s - w.start_s, c))
    out = {}
    for s in STATES:
        rows = per_state[s]
        if not rows:
            raise TrainingError(f"no training trial completes the {s} state")
        d = np.stack([r[0] for r in rows])            # (K, A, 6)
        span = np.array([r[1] for r in rows])         # (K,)
        k = len(rows)
        mean = d.mean(axis=0)
        ddof = params.var_ddof if k > params.var_ddof else 0
        var = d.var(axis=0, ddof=ddof)
        if params.prior_mode == "ratio_of_means":
            mean_span = span.mean()
            prior = mean / mean_span if mean_span > 0 else np.zeros_like(mean)
        else:
            ratio = d / np.where(span > 0, span, np.inf)[:, None, None]
            prior = ratio.mean(axis=0)
        counts = sum(r[2] for r in rows)
        self_count = params.self_count if params.self_count is not None else k
        counts = counts + self_count * np.eye(6)[None]
        out[s] = StateTables(prior, mean, var,
                             normalize_transitions(counts, params.transition_norm), counts)
        out[s].validate()
    return out


def shipped_tables(variant: str = "rcbht-2016") -> dict[str, StateTables]:
    """The original's shipped tables (Appendix D), as stored in
    ``rcbht/data/shipped_tables_20120525.json``.

    ``variant="paper-2012"`` replaces Prior Mating (Fy, PS) by the top-level copy's value, the
    one consistent with the mean table (Appendix D.1, E-47).
    """
    raw = json.loads(resources.files("rcbht").joinpath("data", SHIPPED_TABLES).read_text())
    if raw.get("axes") != list(AXES) or raw.get("llbs") != list(PROB_LLBS):
        raise TrainingError(f"{SHIPPED_TABLES}: unexpected axis or LLB order")
    out = {}
    for s in STATES:
        prior = np.array(raw["prior"][s], float)
        if variant == "paper-2012" and s == "Mating":
            prior[AXES.index("Fy"), PROB_LLBS.index("PS")] = \
                raw["alternatives"]["prior_mating_Fy_PS_top_level"]
        counts = np.array(raw["transition_counts"][s], float)
        total = np.array(raw["transition_total"][s], float)
        out[s] = StateTables(prior, np.array(raw["mean_s"][s], float),
                             np.array(raw["variance_s2"][s], float),
                             counts / total[:, None, None], counts)
        out[s].validate()
    return out
