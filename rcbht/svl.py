"""Snap Verification Layer: thresholds from training HLB beliefs and the verdict (spec §7.5).

Thresholds [RECONSTRUCTION]: average the HLB belief curves B_j(k) of J successful training
trials after aligning them by truncation (``per_state_end``, default: each state truncated to
its shortest training span keeping its last samples, so that the transitional windows of all
trials line up at the state's end; ``per_state``: the same keeping the first samples;
``truncate_global``: the whole Rotation-Snap-Mating curve truncated to the shortest
trial, as the code's ``averageProbResults``), then ``theta_s = stat{mean B(k), k in W_s}`` with W_s
the last ``window`` samples of state s and ``stat`` in {mean, max}.

Verdict: state s passes when ``stat{B(k), k in W_s} >= theta_s``; the SVL level is 1/3 x the number
of consecutive passing states from Rotation; the task succeeds iff Mating's level is reached.
Undefined cases (spec §7.5, last paragraph) are explicit: a state the trial never reaches has
belief 0 and status ``unreached``; a window without a single valid sample has status
``degenerate``. Nothing is ever NaN.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from rcbht.hlb_belief import Curve
from rcbht.state_llbs import STATES

STATISTICS = ("mean", "max")
ALIGNMENTS = ("per_state_end", "per_state", "truncate_global")
COMPARISONS = (">=", ">")
PAPER_THRESHOLDS = {"Rotation": 0.27, "Snap": 0.51, "Mating": 0.74}
"""Thresholds read off the paper's Fig. 7 / §V-D."""


class SVLError(ValueError):
    """Thresholds cannot be derived (no training trial reaches a state, ...)."""


def window_statistic(curve: Curve, window: int, statistic: str) -> float | None:
    """stat over the valid samples among the last ``window``; None when there are none."""
    if statistic not in STATISTICS:
        raise ValueError(f"statistic must be one of {STATISTICS}, got {statistic!r}")
    v, ok = curve.values[-window:], curve.valid[-window:]
    if not ok.any():
        return None
    return float(v[ok].max() if statistic == "max" else v[ok].mean())


def average_curves(curves: Sequence[Curve], length: int, from_end: bool = False) -> Curve:
    """Mean over trials of the first (or last) ``length`` samples, valid samples only."""
    take = (lambda c: c.values[len(c) - length:]) if from_end else (lambda c: c.values[:length])
    keep = (lambda c: c.valid[len(c) - length:]) if from_end else (lambda c: c.valid[:length])
    vals = np.stack([take(c) for c in curves])
    ok = np.stack([keep(c) for c in curves])
    count = ok.sum(axis=0)
    total = np.where(ok, vals, 0.0).sum(axis=0)
    return Curve(total / np.maximum(count, 1), count > 0)


def mean_curves(trials: Sequence[Mapping[str, Curve]], align: str) -> dict[str, Curve]:
    """The averaged training curve B-bar per state (see module docstring)."""
    if align not in ALIGNMENTS:
        raise ValueError(f"align must be one of {ALIGNMENTS}, got {align!r}")
    out = {}
    if align in ("per_state", "per_state_end"):
        for s in STATES:
            curves = [t[s] for t in trials if len(t[s])]
            if not curves:
                raise SVLError(f"no training trial reaches the {s} state")
            out[s] = average_curves(curves, min(len(c) for c in curves),
                                    from_end=align == "per_state_end")
        return out
    usable = [t for t in trials if all(len(t[s]) for s in STATES)]
    if not usable:
        raise SVLError("no training trial reaches all three states")
    # Truncate the concatenated curve to the shortest trial; state spans of that trial.
    shortest = min(usable, key=lambda t: sum(len(t[s]) for s in STATES))
    start = 0
    for s in STATES:
        n = len(shortest[s])
        parts = []
        for t in usable:
            cat_v = np.concatenate([t[x].values for x in STATES])
            cat_ok = np.concatenate([t[x].valid for x in STATES])
            parts.append(Curve(cat_v[start:start + n], cat_ok[start:start + n]))
        out[s] = average_curves(parts, n)
        start += n
    return out


def fit_thresholds(trials: Sequence[Mapping[str, Curve]], window: int, statistic: str,
                   align: str) -> dict[str, float]:
    """theta per state from the training trials' HLB curves."""
    bbar = mean_curves(trials, align)
    out = {}
    for s in STATES:
        v = window_statistic(bbar[s], window, statistic)
        if v is None:
            raise SVLError(f"the averaged {s} belief has no valid sample in its window")
        out[s] = v
    return out


@dataclass(frozen=True)
class StateVerdict:
    state: str
    belief: float
    """stat of B over the state's transitional window (0 when unreached or degenerate)."""
    threshold: float
    passed: bool
    status: str
    """``ok`` (passed), ``below_threshold``, ``unreached`` or ``degenerate``."""

    def to_json(self) -> dict:
        return {"belief": self.belief, "threshold": self.threshold, "passed": self.passed,
                "status": self.status}


@dataclass(frozen=True)
class Verdict:
    success: bool
    failed_state: str | None
    level: float
    """SVL level: 1/3 x consecutive passing states from Rotation."""
    states: dict[str, StateVerdict]

    def beliefs_json(self) -> dict:
        d = {s: v.to_json() for s, v in self.states.items()}
        d["svl_level"] = self.level
        return d


def verdict(curves: Mapping[str, Curve], thresholds: Mapping[str, float], window: int,
            statistic: str, comparison: str = ">=") -> Verdict:
    """The SVL verdict of one trial from its HLB curves."""
    if comparison not in COMPARISONS:
        raise ValueError(f"comparison must be one of {COMPARISONS}, got {comparison!r}")
    states = {}
    for s in STATES:
        c = curves[s]
        theta = float(thresholds[s])
        if len(c) == 0:
            states[s] = StateVerdict(s, 0.0, theta, False, "unreached")
            continue
        b = window_statistic(c, window, statistic)
        if b is None:
            states[s] = StateVerdict(s, 0.0, theta, False, "degenerate")
            continue
        ok = b >= theta if comparison == ">=" else b > theta
        states[s] = StateVerdict(s, b, theta, bool(ok), "ok" if ok else "below_threshold")
    failed = next((s for s in STATES if not states[s].passed), None)
    n_pass = STATES.index(failed) if failed else len(STATES)
    return Verdict(failed is None, failed, n_pass / 3.0, states)
